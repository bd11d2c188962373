"""The client side of the handshake: read SERVER_HELLO, send HELLO (with the HMAC of the
server's nonce when there is a token), read WELCOME or REJECT. Shared by controllers,
the swap command and the conformance tests. Drives an injected connection; no I/O here.

`answer_server_hello` and `take_welcome` are its two halves, for a client that is handed
each message instead of waiting for it (the inline transport, controller_client/inline.py).
"""
from __future__ import annotations

from . import errors as E
from .auth import auth_tag
from .channel import Channel
from .lockstep import Side
from .messages import PROTOCOL, Hello, Message, Reject, ServerHello, Welcome


def client_handshake(conn, *, name: str, role: str, token: bytes | None, timeout: float,
                     standby=False, shadow=False, takeover=False, watch=False,
                     group: str | None = None) -> tuple[Channel, Welcome]:
    ch = Channel(conn, Side.CLIENT)
    try:
        answer_server_hello(ch, ch.recv(timeout), name=name, role=role, token=token,
                            standby=standby, shadow=shadow, takeover=takeover, watch=watch, group=group)
        return ch, take_welcome(ch, ch.recv(timeout))
    except E.Rejected:
        raise
    except E.PantocosimError as e:
        ch.fail(e)  # e.g. ERROR version: the server learns why at once, not at its deadline
        raise


def answer_server_hello(ch: Channel, hello: Message, *, name: str, role: str, token: bytes | None,
                        standby=False, shadow=False, takeover=False, watch=False,
                        group: str | None = None) -> None:
    """Check the server's first message and send our HELLO."""
    if not isinstance(hello, ServerHello):  # the table allows nothing else first
        raise E.UnexpectedMessage(f"expected SERVER_HELLO, got {hello.type.name}", peer=ch.peer)
    if hello.protocol != PROTOCOL:
        raise E.VersionMismatch(f"server speaks {hello.protocol!r}, this client speaks {PROTOCOL!r}: "
                                "upgrade one side", peer=ch.peer)
    tag = auth_tag(token, hello.nonce) if token is not None else None
    ch.send(Hello(PROTOCOL, role, name, tag, standby, shadow, takeover, watch, group))
    ch.name = hello.server  # remembered for the peer's name once welcomed


def take_welcome(ch: Channel, reply: Message) -> Welcome:
    """The server's answer to our HELLO: WELCOME, or REJECT raised as Rejected."""
    if isinstance(reply, Reject):
        ch.close()
        raise E.Rejected(f"rejected [{reply.code}]: {reply.reason}", peer=ch.peer)
    ch.peer = f"plant {ch.name!r} ({ch.conn.peer})"
    return reply
