"""A Channel is one live protocol connection: codec + lockstep state machine on top of a
transport connection (anything with send(bytes), recv(timeout) -> bytes, close(), peer).

It imports no I/O itself; the transport object it is handed does the moving of bytes.
Both the plant server and the controller client talk through it, so both enforce the
same rules, and a `tap` sees every payload both ways (for the wire recording).
"""
from __future__ import annotations

from typing import Callable

from . import errors as E
from .codec import decode, encode
from .lockstep import Lockstep, Side
from .messages import Control, Error, Message, MsgType, State, Step
from .step_codec import pack_step, unpack_step
from .transports.base import Connection, TapsWire

Tap = Callable[[str, bytes, "int | None"], None]  # (direction "tx"|"rx", payload, step)
_step = Step._make
_STATE, _CONTROL = int(MsgType.STATE), int(MsgType.CONTROL)


class NotAStep(Exception):
    """recv_step's other outcome: where the next step was expected, the peer sent `message`,
    one the table allows there (to a controller: BYE, ACTIVATE, DEACTIVATE). Not an error:
    the caller acts on the message. A plant never gets one: after STATE the table allows the
    controller nothing but CONTROL (or ERROR, which raises PeerError)."""

    def __init__(self, message: Message):
        self.message = message
        super().__init__(f"{message.type.name} where a step was expected")


def _with_context(e: E.PantocosimError, peer: str, step: int | None) -> E.PantocosimError:
    """The same error, now naming the peer and the step (codec errors know neither)."""
    if e.peer != peer or (e.step is None and step is not None):
        new = type(e)(e.message, peer=peer, step=e.step if e.step is not None else step)
        new.__cause__ = e.__cause__
        return new
    return e


class Channel:
    __slots__ = ("conn", "machine", "_tap", "name")

    def __init__(self, conn: Connection, side: Side, *, peer: str | None = None, tap: Tap | None = None):
        self.conn = conn
        self.machine = Lockstep(side, peer or conn.peer)
        self.tap = tap
        self.name = ""  # the other side's own name, once it said it (SERVER_HELLO's `server`)

    @property
    def tap(self) -> Tap | None:
        return self._tap

    @tap.setter
    def tap(self, tap: Tap | None) -> None:
        """Sees every payload both ways. A connection that translates (transports/raw.py: the
        raw peer speaks no protocol) gets it too, for the bytes it really moved."""
        self._tap = tap
        if isinstance(self.conn, TapsWire):
            self.conn.wire_tap = tap

    @property
    def peer(self) -> str:
        return self.machine.peer

    @peer.setter
    def peer(self, value: str) -> None:
        self.machine.peer = value

    def send(self, m: Message) -> None:
        self.machine.send(m)
        self._send_payload(encode(m), getattr(m, "k", None))

    def send_state(self, k: int, y) -> None:
        """Hot path for the plant: one STATE."""
        self._send_step(_STATE, k, y, self.machine.n_meas)

    def send_control(self, k: int, u) -> None:
        """Hot path for the controller: one CONTROL."""
        self._send_step(_CONTROL, k, u, self.machine.n_ctrl)

    def _send_step(self, code: int, k: int, values, n: int) -> None:
        m = self.machine
        payload = pack_step(code, k, values, n)
        if payload is None or not m.advance(code, k, m.side):
            message = State(k, tuple(values)) if code == _STATE else Control(k, tuple(values))
            m.send(message)            # the table and the vector rule: raises what is wrong
            payload = encode(message)  # or it fits after all (values the hot path does not take)
        self._send_payload(payload, k)

    def _send_payload(self, payload: bytes, k) -> None:
        if self._tap:
            self._tap("tx", payload, k)
        self.conn.send(payload)

    def recv_step(self, timeout: float, code: int, *, step: int | None = None) -> Step:
        """The next step: the STATE (code STATE, controller side) or CONTROL (code CONTROL,
        plant side) the table expects, as a Step. The common case takes the hot path
        (step_codec.unpack_step + Lockstep.advance); anything else gets `recv`'s full checks and either
        raises (a protocol error, PeerError, PeerClosed, PeerTimeout), is still the expected
        step (a Step), or is another message the table allows here: NotAStep carries it."""
        try:
            payload = self.conn.recv(timeout)
        except E.PantocosimError as e:
            raise _with_context(e, self.peer, step) from None
        m = self.machine
        hit = unpack_step(payload, code, m.n_meas if code == _STATE else m.n_ctrl)
        if hit is not None and m.advance(code, hit[0], m.peer_side):
            if self._tap:
                self._tap("rx", payload, hit[0])
            return hit
        m = self._check(payload, step)
        if m.type != code:
            raise NotAStep(m)
        return _step((m.k, list(m.y if isinstance(m, State) else m.u)))

    def recv(self, timeout: float, *, step: int | None = None) -> Message:
        """The next message, checked against the table. Raises PeerError when the peer
        sent ERROR, the transport's PeerClosed / PeerTimeout, or a RemoteProtocolError."""
        try:
            payload = self.conn.recv(timeout)
        except E.PantocosimError as e:
            raise _with_context(e, self.peer, step) from None
        return self._check(payload, step)

    def _check(self, payload: bytes, step: int | None) -> Message:
        try:
            m = decode(payload)
            if self._tap:
                self._tap("rx", payload, getattr(m, "k", step))
            self.machine.receive(m)
        except E.PantocosimError as e:
            raise _with_context(e, self.peer, step) from None
        if isinstance(m, Error):
            raise E.PeerError(f"peer gave up: [{m.code}] {m.message}", peer=self.peer, step=step)
        return m

    def give_up(self, error: E.PantocosimError) -> None:
        """End the connection over `error`: a peer that broke the protocol learns why (ERROR,
        then close); a connection that failed by itself (closed, timed out) is only closed."""
        if isinstance(error, E.RemoteProtocolError):
            self.fail(error)
        else:
            self.close()

    def fail(self, error: E.PantocosimError) -> None:
        """Tell the peer why we give up (best effort), then close."""
        code = getattr(error, "code", "error")
        try:
            if not self.machine.closed:
                self.send(Error(code, error.message if isinstance(error, E.PantocosimError) else str(error)))
        except E.PantocosimError:
            pass
        self.close()

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # closing must never raise over the original problem
            pass
