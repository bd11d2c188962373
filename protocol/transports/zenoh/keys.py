"""A secret per Zenoh connection, and samples only its two ends can make.

On a Zenoh network every session may subscribe to `pantocosim/**` and publish on any key, so
a connection's key expressions are no secret. Each connection agrees a key instead: the client's
announce carries an ephemeral X25519 public value, the listener's reply its own (RFC 7748), and
both derive the same 32-byte key, which nobody who only watches the network can compute. Every
sample of the connection then carries, in its attachment, its kind, its sequence number and a
16-byte HMAC-SHA256 tag over the direction, the kind, the number and the payload: a sample
another session injects (or replays) fails the check and is dropped, and so it can neither
answer a STATE nor end the connection.

X25519 is the function of RFC 7748 §5 (the Montgomery ladder on Curve25519), checked against
the RFC's test vectors (tests/protocol/transports/test_zenoh_security.py); a few ms per connection.
"""
from __future__ import annotations

import hashlib
import hmac
import os

P = 2**255 - 19
A24 = 121665
BASE_U = (9).to_bytes(32, "little")
TAG = 16     # bytes of the HMAC kept
HEAD = 1 + 8  # kind, sequence number (big-endian)


def x25519(scalar: bytes, u: bytes) -> bytes:
    """RFC 7748 X25519(k, u): 32-byte little-endian scalar and u-coordinate."""
    k = bytearray(scalar)
    k[0] &= 248
    k[31] &= 127
    k[31] |= 64
    n = int.from_bytes(k, "little")
    x1 = int.from_bytes(u, "little") & ((1 << 255) - 1)
    x2, z2, x3, z3, swap = 1, 0, x1, 1, 0
    for t in range(254, -1, -1):
        bit = (n >> t) & 1
        swap ^= bit
        if swap:
            x2, x3, z2, z3 = x3, x2, z3, z2
        swap = bit
        a, b = (x2 + z2) % P, (x2 - z2) % P
        aa, bb = a * a % P, b * b % P
        e = (aa - bb) % P
        c, d = (x3 + z3) % P, (x3 - z3) % P
        da, cb = d * a % P, c * b % P
        x3 = (da + cb) ** 2 % P
        z3 = x1 * (da - cb) ** 2 % P
        x2 = aa * bb % P
        z2 = e * (aa + A24 * e) % P
    if swap:
        x2, z2 = x3, z3
    return (x2 * pow(z2, P - 2, P) % P).to_bytes(32, "little")


class Ephemeral:
    """One side's key pair for one connection."""

    def __init__(self):
        self._secret = os.urandom(32)
        self.public = x25519(self._secret, BASE_U)

    def key(self, peer_public: bytes, cid: str, client_public: bytes, server_public: bytes) -> bytes:
        if not (isinstance(peer_public, bytes) and len(peer_public) == 32):
            raise ValueError("the peer's public value must be 32 bytes")
        shared = x25519(self._secret, peer_public)
        if shared == bytes(32):  # a low-order point: no secret at all
            raise ValueError("the peer's public value is not acceptable")
        return hashlib.sha256(b"pantocosim zenoh connection v2\0" + shared + cid.encode()
                              + client_public + server_public).digest()


def seal(key: bytes, direction: bytes, kind: bytes, seq: int, payload: bytes) -> bytes:
    """The attachment of one sample: kind, sequence number, tag."""
    head = kind + seq.to_bytes(8, "big")
    return head + hmac.digest(key, direction + head + payload, "sha256")[:TAG]


def opened(key: bytes, direction: bytes, attachment: bytes, payload: bytes, want_seq: int) -> bytes | None:
    """The kind of an authentic sample numbered `want_seq`, or None (forged, replayed, foreign)."""
    if len(attachment) != HEAD + TAG or int.from_bytes(attachment[1:HEAD], "big") != want_seq:
        return None
    good = hmac.digest(key, direction + attachment[:HEAD] + payload, "sha256")[:TAG]
    return attachment[:1] if hmac.compare_digest(good, attachment[HEAD:]) else None
