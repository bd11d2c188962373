"""The announce and its reply, the two messages of a Zenoh connection's handshake (SPEC §2.3):
what a client announces, what the listener answers (its public value and the keys'
confirmation, or an error), and which reply a client takes. Part of the zenoh transport
(the package docstring describes the protocol)."""
from __future__ import annotations

import hmac

import msgpack

from protocol.transports.zenoh.keys import Ephemeral, Keys, announce_tag

ANNOUNCE_VERSION = 3  # 3: keys bound to the token (HKDF), the reply confirms them, samples AES-GCM sealed


def announce(prefix: str, cid: str, zid: str, public: bytes, token: bytes | None) -> bytes:
    """A client's announce: its connection id, session and public value, and with a token
    the tag that proves it."""
    hello = {"v": ANNOUNCE_VERSION, "cid": cid, "zid": zid, "x": public}
    if token:
        hello["t"] = announce_tag(token, prefix, cid, public)
    return msgpack.packb(hello)


def reply_ok(query, prefix: str, cid: str, zid: str, server_x: bytes, confirm: bytes) -> None:
    """The listener's answer: its public value and the confirmation of the keys."""
    try:
        query.reply(f"{prefix}/accept", msgpack.packb({"v": ANNOUNCE_VERSION, "cid": cid, "zid": zid,
                                                       "x": server_x, "ok": confirm}))
    except Exception:
        pass  # the client gave up on this announce; it repeats it


def reply_err(query, why: str) -> None:
    """An error reply (the client shows it when nothing better comes)."""
    try:
        query.reply_err(why.encode())
    except Exception:
        pass


def confirmed(sample, mine: Ephemeral, token: bytes | None, prefix: str,
              cid: str) -> tuple[tuple[Keys, dict] | None, str | None]:
    """((keys, reply), None) for a reply whose confirmation proves it knows the keys (so, with a
    token, that it knows the token); (None, why not) otherwise."""
    try:
        answer = msgpack.unpackb(sample.payload.to_bytes())
        server_x = answer["x"]
        keys = mine.keys(server_x, token, prefix, cid, mine.public, server_x)
    except Exception:
        return None, "a reply on the accept key was not a pantocosim plant's (announce version " \
                     f"{ANNOUNCE_VERSION})"
    if answer.get("cid") != cid or not (isinstance(answer.get("ok"), bytes)
                                        and hmac.compare_digest(answer["ok"], keys.confirm)):
        return None, ("a reply did not prove the token (another session answered the announce, or the plant "
                      "has another token)" if token else "a reply did not confirm the keys")
    return (keys, answer), None
