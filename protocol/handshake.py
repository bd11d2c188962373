"""The client side of the handshake: read SERVER_HELLO, send HELLO (with the HMAC of the
server's nonce when there is a token), read WELCOME or REJECT. Shared by controllers,
the swap command and the conformance tests. Drives an injected connection; no I/O here."""
from __future__ import annotations

from . import errors as E
from .auth import auth_tag
from .channel import Channel
from .lockstep import Side
from .messages import PROTOCOL, Hello, Reject, ServerHello, Welcome


def client_handshake(conn, *, name: str, role: str, token: bytes | None, timeout: float,
                     standby=False, shadow=False, takeover=False) -> tuple[Channel, Welcome]:
    ch = Channel(conn, Side.CLIENT)
    try:
        return _handshake(ch, conn, name, role, token, timeout, standby, shadow, takeover)
    except E.Rejected:
        raise
    except E.PantocosimError as e:
        ch.fail(e)  # e.g. ERROR version: the server learns why at once, not at its deadline
        raise


def _handshake(ch, conn, name, role, token, timeout, standby, shadow, takeover):
    hello = ch.recv(timeout)
    if not isinstance(hello, ServerHello):  # the table allows nothing else first
        raise E.UnexpectedMessage(f"expected SERVER_HELLO, got {hello.type.name}", peer=ch.peer)
    if hello.protocol != PROTOCOL:
        raise E.VersionMismatch(f"server speaks {hello.protocol!r}, this client speaks {PROTOCOL!r}: "
                                "upgrade one side", peer=ch.peer)
    tag = auth_tag(token, hello.nonce) if token is not None else None
    ch.send(Hello(PROTOCOL, role, name, tag, standby, shadow, takeover))
    reply = ch.recv(timeout)
    if isinstance(reply, Reject):
        ch.close()
        raise E.Rejected(f"rejected [{reply.code}]: {reply.reason}", peer=ch.peer)
    ch.peer = f"plant {hello.server!r} ({conn.peer})"
    return ch, reply
