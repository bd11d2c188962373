"""Keys per Zenoh connection, bound to the shared token, and samples only its two ends can
make or read. All primitives come from the `cryptography` package (OpenSSL): X25519, HKDF-SHA256,
AES-256-GCM; the announce tag is the standard library's HMAC-SHA256.

On a Zenoh network every session may subscribe to `pantocosim/**` and publish on any key, so a
connection's key expressions are no secret. Each connection agrees keys instead (SPEC §2.3):

* the client's announce carries an ephemeral X25519 public value and, when the client has a
  token, a tag HMAC(token, transcript of the announce): the listener answers only announces
  whose tag opens under a token it knows (or, when the plant has no token, untagged ones);
* the reply carries the listener's public value and a *confirmation* derived from the keys;
* both keys come from HKDF(salt = the token, ikm = the X25519 secret, info = the whole
  transcript: prefix, connection id, both public values). So a party in the middle that lacks
  the token cannot compute them even if it answers the announce itself and relays everything
  else: its reply does not confirm, and none of its samples opens.

Every sample is `seq (8 bytes, big-endian) || AES-GCM(key of its direction, nonce = seq,
kind || payload)`: confidential, authentic, in order; a sample that does not open is dropped.
"""
from __future__ import annotations

import hmac

from cryptography.exceptions import InvalidTag
from cryptography.hazmat.primitives import hashes
from cryptography.hazmat.primitives.asymmetric.x25519 import X25519PrivateKey, X25519PublicKey
from cryptography.hazmat.primitives.ciphers.aead import AESGCM
from cryptography.hazmat.primitives.kdf.hkdf import HKDF

LABEL = b"pantocosim zenoh v3\0"
TAG = 16          # bytes of the announce tag and of the confirmation
SEQ = 8           # bytes of the sequence number in front of every sample
OVERHEAD = SEQ + 1 + 16  # sequence number, kind, GCM tag
_NONCE_PAD = bytes(12 - SEQ)  # a GCM nonce is 12 bytes: zeros, then the sequence number


def _transcript(prefix: str, cid: str, client_x: bytes, server_x: bytes = b"") -> bytes:
    p, c = prefix.encode(), cid.encode()
    return LABEL + len(p).to_bytes(2, "big") + p + len(c).to_bytes(2, "big") + c + client_x + server_x


def announce_tag(token: bytes, prefix: str, cid: str, client_x: bytes) -> bytes:
    """What a token holder puts in its announce: proof of the token over what it announces."""
    return hmac.digest(token, b"announce\0" + _transcript(prefix, cid, client_x), "sha256")[:TAG]


def token_of_announce(tokens, tag, prefix: str, cid: str, client_x: bytes) -> bytes | None:
    """The token (of `tokens`) under which `tag` opens, or None."""
    if not (isinstance(tag, bytes) and len(tag) == TAG):
        return None
    for token in tokens:
        if hmac.compare_digest(announce_tag(token, prefix, cid, client_x), tag):
            return token
    return None


class Keys:
    """The two sealing keys and the confirmation of one connection."""

    def __init__(self, c2s: bytes, s2c: bytes, confirm: bytes):
        self.c2s, self.s2c, self.confirm = AESGCM(c2s), AESGCM(s2c), confirm


class Ephemeral:
    """One side's X25519 key pair for one connection."""

    def __init__(self):
        self._secret = X25519PrivateKey.generate()
        self.public = self._secret.public_key().public_bytes_raw()

    def keys(self, peer_public, token: bytes | None, prefix: str, cid: str,
             client_x: bytes, server_x: bytes) -> Keys:
        if not (isinstance(peer_public, bytes) and len(peer_public) == 32):
            raise ValueError("the peer's public value must be 32 bytes")
        try:
            shared = self._secret.exchange(X25519PublicKey.from_public_bytes(peer_public))
        except ValueError:  # OpenSSL refuses a low-order point (an all-zero secret)
            raise ValueError("the peer's public value is not acceptable") from None
        okm = HKDF(hashes.SHA256(), 32 + 32 + TAG, salt=token or b"",
                   info=_transcript(prefix, cid, client_x, server_x)).derive(shared)
        return Keys(okm[:32], okm[32:64], okm[64:])


def seal(aead: AESGCM, seq: int, kind: bytes, payload: bytes) -> bytes:
    """One sample: its number in clear, then kind and payload encrypted and authenticated."""
    n = seq.to_bytes(SEQ, "big")
    return n + aead.encrypt(_NONCE_PAD + n, kind + payload, None)


def opened(aead: AESGCM, sample: bytes, want_seq: int) -> tuple[int, bytes, bytes] | None:
    """(number, kind, payload) of an authentic sample numbered `want_seq` or later, or None
    (forged, foreign, damaged, or a replay: numbered before `want_seq`, not even decrypted)."""
    if len(sample) < OVERHEAD:
        return None
    seq = int.from_bytes(sample[:SEQ], "big")
    if seq < want_seq:
        return None
    try:
        plain = aead.decrypt(_NONCE_PAD + sample[:SEQ], sample[SEQ:], None)
    except InvalidTag:
        return None
    return seq, plain[:1], plain[1:]


def zenoh_login(token: bytes) -> tuple[str, str]:
    """Zenoh user and password derived from a token (one way: neither reveals the token).
    With them, Zenoh itself refuses a link from a session that lacks the token."""
    okm = HKDF(hashes.SHA256(), 40, salt=None, info=b"pantocosim zenoh usrpwd v1").derive(token)
    return "pantocosim-" + okm[:8].hex(), okm[8:].hex()
