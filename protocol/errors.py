"""The error tree shared by both sides of a pantocosim connection.

Local errors mean *we* broke the protocol (a bug in our code); remote errors mean the
peer did. Transports translate their own exceptions into PeerClosed / PeerTimeout /
ConnectError so that no caller ever sees a socket or zenoh exception. Every error
carries the peer and the step it happened at, and its message says what to do.
"""
from __future__ import annotations


class PantocosimError(Exception):
    """Base of every error pantocosim raises on purpose."""

    code = "error"

    def __init__(self, message: str, *, peer: str | None = None, step: int | None = None):
        self.message = message
        self.peer = peer
        self.step = step
        super().__init__(self._render())

    def _render(self) -> str:
        where = []
        if self.peer:
            where.append(self.peer)
        if self.step is not None:
            where.append(f"step {self.step}")
        return f"{', '.join(where)}: {self.message}" if where else self.message


# --- protocol ------------------------------------------------------------------------


class ProtocolError(PantocosimError):
    code = "protocol"


class LocalProtocolError(ProtocolError):
    """We were about to send something the protocol forbids (a bug on this side)."""

    code = "local"


class RemoteProtocolError(ProtocolError):
    """The peer sent something the protocol forbids."""

    code = "protocol"


class MalformedMessage(RemoteProtocolError):
    code = "malformed"


class UnknownMessageType(RemoteProtocolError):
    code = "unknown-type"


class UnexpectedMessage(RemoteProtocolError):
    """A known message in a state where the transition table has no entry for it."""

    code = "unexpected"


class WrongStep(RemoteProtocolError):
    code = "wrong-step"


class DuplicateControl(RemoteProtocolError):
    code = "duplicate-control"


class WrongLength(RemoteProtocolError):
    code = "wrong-length"


class NonFiniteValue(RemoteProtocolError):
    code = "non-finite"


class ImplausibleValue(RemoteProtocolError):
    """A raw+tcp peer's numbers that no controller sends (subnormal, far beyond the control's
    limits) on the first steps: most likely the wrong byte order. Raised by the raw adapter,
    never sent as a code on the wire (the raw peer speaks no protocol)."""
    code = "implausible"


class FrameTooLarge(RemoteProtocolError):
    code = "frame-too-large"


class VersionMismatch(RemoteProtocolError):
    code = "version"


class AuthError(RemoteProtocolError):
    code = "auth"


class PeerError(RemoteProtocolError):
    """The peer sent ERROR: it gave up on the connection and told us why."""

    code = "peer-error"


class Rejected(PantocosimError):
    """The server answered HELLO with REJECT."""

    code = "rejected"


# --- transport -----------------------------------------------------------------------


class TransportError(PantocosimError):
    code = "transport"


class PeerClosed(TransportError):
    code = "closed"


class PeerTimeout(TransportError):
    code = "timeout"


class ConnectError(TransportError):
    code = "connect"


class OutOfResources(TransportError):
    """The listener could not take a connection now (no file descriptors, no buffers): the
    listener itself is fine, accepting again later may work."""

    code = "resources"


# --- configuration -------------------------------------------------------------------


class ConfigError(PantocosimError):
    """A setting that cannot work (e.g. a public bind without a token)."""

    code = "config"


REMOTE_ERRORS_BY_CODE: dict[str, type[RemoteProtocolError]] = {
    cls.code: cls
    for cls in (
        MalformedMessage, UnknownMessageType, UnexpectedMessage, WrongStep, DuplicateControl,
        WrongLength, NonFiniteValue, FrameTooLarge, VersionMismatch, AuthError,
    )
}
