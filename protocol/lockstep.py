"""The lockstep state machine of one connection, as ONE transition table used by both
sides. Each side feeds it what it sends (`send`) and what it receives (`receive`); a
message the table does not allow is a LocalProtocolError when we send it and the
matching RemoteProtocolError when the peer does. Pure: no I/O, no clocks.
"""
from __future__ import annotations

from enum import Enum
from math import isfinite as _isfinite

from . import errors as E
from .messages import (
    PROTOCOL, ROLES, Activate, Control, Deactivate, Hello, Message, MsgType, State, Welcome,
)
from .vectors import misfit


class Side(Enum):
    SERVER = "server"
    CLIENT = "client"


class St(Enum):
    AWAIT_SERVER_HELLO = "await SERVER_HELLO"
    AWAIT_HELLO = "await HELLO"
    AWAIT_WELCOME = "await WELCOME"
    IDLE = "idle"                    # controller between steps (active or standby)
    AWAIT_CONTROL = "await CONTROL"  # controller owes the CONTROL of the last STATE
    ADMIN_IDLE = "admin idle"
    AWAIT_SWAP_RESULT = "await SWAP_RESULT"
    OBSERVING = "observing"
    CLOSED = "closed"


S, C = Side.SERVER, Side.CLIENT
T = MsgType

# (state, sender, message type) -> next state. ERROR from either side and BYE from the
# server close the connection from any open state and are handled outside the table.
TRANSITIONS: dict[tuple[St, Side, MsgType], St] = {
    (St.AWAIT_SERVER_HELLO, S, T.SERVER_HELLO): St.AWAIT_HELLO,
    (St.AWAIT_HELLO, C, T.HELLO): St.AWAIT_WELCOME,
    (St.AWAIT_WELCOME, S, T.WELCOME): St.IDLE,      # refined by role, see _after_welcome
    (St.AWAIT_WELCOME, S, T.REJECT): St.CLOSED,
    (St.IDLE, S, T.STATE): St.AWAIT_CONTROL,
    (St.AWAIT_CONTROL, C, T.CONTROL): St.IDLE,
    (St.IDLE, S, T.ACTIVATE): St.IDLE,
    (St.IDLE, S, T.DEACTIVATE): St.IDLE,
    (St.ADMIN_IDLE, C, T.SWAP): St.AWAIT_SWAP_RESULT,
    (St.AWAIT_SWAP_RESULT, S, T.SWAP_RESULT): St.ADMIN_IDLE,
    (St.OBSERVING, S, T.STATE): St.OBSERVING,
    (St.OBSERVING, S, T.CONTROL): St.OBSERVING,  # the copy of the CONTROL the plant applied (HELLO watch)
    (St.OBSERVING, S, T.NOTICE): St.OBSERVING,
}
# The step cycle, read off the table so the hot paths cannot drift from it.
_STEP_IDLE = St.IDLE
_STEP_OPEN = TRANSITIONS[(St.IDLE, S, T.STATE)]
assert TRANSITIONS[(_STEP_OPEN, C, T.CONTROL)] is _STEP_IDLE
_STATE, _CONTROL = int(T.STATE), int(T.CONTROL)
AFTER_WELCOME = {"controller": St.IDLE, "admin": St.ADMIN_IDLE, "observer": St.OBSERVING}


class Lockstep:
    """Tracks one connection. `peer` names the other side in every error message."""

    __slots__ = ("side", "peer_side", "peer", "state", "role", "n_meas", "n_ctrl", "last_state_k",
                 "next_k", "last_control_k")

    def __init__(self, side: Side, peer: str = "peer"):
        self.side = side
        self.peer_side = C if side is S else S  # the sender of what this machine receives
        self.peer = peer
        self.state = St.AWAIT_SERVER_HELLO
        self.role: str | None = None
        self.n_meas = self.n_ctrl = 0
        self.last_state_k: int | None = None   # k of the STATE now owed an answer
        self.next_k: int | None = None         # the only k the next STATE may carry
        self.last_control_k: int | None = None

    # The two entry points: the same checks, errors attributed to the right side.
    def send(self, m: Message) -> None:
        self._apply(m, sender=self.side, remote=False)

    def receive(self, m: Message) -> None:
        self._apply(m, sender=self.peer_side, remote=True)

    # The hot path: the common step, by the same table. The caller has checked the vector
    # (protocol/step_codec.py: n values, all finite); anything unusual returns False and the
    # caller takes `send` / `receive`, whose verdict and message count (tests/protocol/test_fuzz.py
    # holds the two paths to each other).
    def advance(self, code: int, k: int, sender: Side) -> bool:
        """True, and the step cycle moves on, if `sender` may send the per-step message `code`
        for step k here; False, and nothing changes, otherwise."""
        if code == _STATE:
            if sender is S and self.state is _STEP_IDLE and k == self.next_k:
                self.state, self.last_state_k, self.next_k = _STEP_OPEN, k, k + 1
                return True
        elif code == _CONTROL and sender is C and self.state is _STEP_OPEN and k == self.last_state_k:
            self.state, self.last_control_k = _STEP_IDLE, k
            return True
        return False

    @property
    def closed(self) -> bool:
        return self.state is St.CLOSED

    def _fail(self, cls: type[E.RemoteProtocolError], msg: str, remote: bool, step=None):
        if remote:
            raise cls(msg, peer=self.peer, step=step)
        raise E.LocalProtocolError(f"[{cls.code}] {msg}", peer=self.peer, step=step)

    def _apply(self, m: Message, sender: Side, remote: bool) -> None:
        t = m.type
        if self.state is St.CLOSED:
            self._fail(E.UnexpectedMessage, f"{t.name} after the connection was closed", remote)
        if t is T.ERROR or (t is T.BYE and sender is S):
            self.state = St.CLOSED
            return
        nxt = TRANSITIONS.get((self.state, sender, t))
        if nxt is None:
            self._unexpected(m, sender, remote)
        check = _CHECKS.get(t)
        if check is not None:
            check(self, m, remote)
        if t is T.WELCOME:
            nxt = AFTER_WELCOME[self.role]
        elif t is T.DEACTIVATE and m.leave:  # dismissed: nothing more on this connection (SPEC §4.10)
            nxt = St.CLOSED
        self.state = nxt

    def _unexpected(self, m: Message, sender: Side, remote: bool):
        t = m.type
        if t is T.CONTROL and self.state is St.IDLE and m.k == self.last_control_k:
            self._fail(E.DuplicateControl, f"a second CONTROL for step {m.k}: "
                       "exactly one CONTROL answers each STATE", remote, m.k)
        if t is T.CONTROL and self.state is St.IDLE:
            self._fail(E.UnexpectedMessage, f"CONTROL for step {m.k} but no STATE is waiting "
                       "for an answer", remote, m.k)
        who = "server" if sender is S else "client"
        self._fail(E.UnexpectedMessage, f"{t.name} from the {who} is not allowed in state "
                   f"'{self.state.value}'", remote, getattr(m, "k", None))

    # --- per-message checks (run before the transition is taken) ---------------------

    def _check_hello(self, m: Hello, remote: bool):
        # A bad HELLO still moves the connection on: the only thing left to send is REJECT.
        self.state = St.AWAIT_WELCOME
        if m.protocol != PROTOCOL:
            self._fail(E.VersionMismatch, f"client speaks {m.protocol!r}, this server speaks "
                       f"{PROTOCOL!r}: upgrade one side", remote)
        if m.role not in ROLES:
            if remote:  # the server answers REJECT role after its auth check (SPEC.md §6.4)
                return
            self._fail(E.MalformedMessage, f"unknown role {m.role!r}; roles are {', '.join(ROLES)}", remote)
        self.role = m.role

    def _check_welcome(self, m: Welcome, remote: bool):
        if self.role is None:
            self._fail(E.UnexpectedMessage, "WELCOME for a HELLO of an unknown role: only REJECT may follow", remote)
        self.n_meas, self.n_ctrl = len(m.measurements), len(m.controls)
        self.next_k = m.start_step if m.active else None

    def _check_state(self, m: State, remote: bool):
        if self.next_k is not None and m.k != self.next_k:
            self._fail(E.WrongStep, f"STATE for step {m.k}, expected step {self.next_k}", remote, m.k)
        if self.next_k is None and self.last_state_k is not None and m.k <= self.last_state_k:
            self._fail(E.WrongStep, f"STATE for step {m.k} after step {self.last_state_k}", remote, m.k)
        self._check_vector(m.y, self.n_meas, "STATE", "measurements", m.k, remote)
        self.last_state_k = m.k
        self.next_k = m.k + 1

    def _check_control(self, m: Control, remote: bool):
        if self.state is St.OBSERVING and m.k == self.last_control_k:
            self._fail(E.DuplicateControl, f"a second CONTROL copy for step {m.k}", remote, m.k)
        if m.k != self.last_state_k and m.k == self.last_control_k:  # e.g. after STATE k+1 went out
            self._fail(E.DuplicateControl, f"a second CONTROL for step {m.k}: exactly one CONTROL answers "
                       "each STATE", remote, m.k)
        if m.k != self.last_state_k:
            self._fail(E.WrongStep, f"CONTROL for step {m.k}, but the open step is "
                       f"{self.last_state_k}", remote, self.last_state_k)
        self._check_vector(m.u, self.n_ctrl, "CONTROL", "controls", m.k, remote)
        self.last_control_k = m.k

    def _check_vector(self, v, n, name, what, k, remote):
        bad = misfit(v, n)
        if bad is None:
            return
        cls, i = bad
        if cls is E.WrongLength:
            self._fail(cls, f"{name} carries {i} values, the session has {n} {what}", remote, k)
        self._fail(cls, f"{name} value {i} is {v[i]!r}: values must be finite", remote, k)

    def _check_activate(self, m: Activate, remote: bool):
        for row in m.history:  # [k_j, y_1 .. y_n], k_j before k (SPEC §4.9)
            if len(row) != self.n_meas + 1:
                self._fail(E.WrongLength, f"ACTIVATE history row has {len(row)} values, expected 1 + "
                           f"{self.n_meas} (the step, then one per measurement)", remote, m.k)
            if not all(map(_isfinite, row)):
                self._fail(E.NonFiniteValue, "ACTIVATE history rows must be finite", remote, m.k)
            if row[0] >= m.k:
                self._fail(E.WrongStep, f"ACTIVATE history row of step {row[0]:g}, not before step {m.k}", remote, m.k)
        self.next_k = m.k
        self.last_state_k = None

    def _check_deactivate(self, m: Deactivate, remote: bool):
        self.next_k = None

    def _check_notice(self, m, remote: bool):
        if m.dropped < 0:
            self._fail(E.MalformedMessage, f"NOTICE.dropped is {m.dropped}: a count, never negative", remote)
        if m.dropped:  # steps were left out: the next STATE may skip ahead (but never back)
            self.next_k = None


_CHECKS = {
    T.HELLO: Lockstep._check_hello,
    T.WELCOME: Lockstep._check_welcome,
    T.STATE: Lockstep._check_state,
    T.CONTROL: Lockstep._check_control,
    T.ACTIVATE: Lockstep._check_activate,
    T.DEACTIVATE: Lockstep._check_deactivate,
    T.NOTICE: Lockstep._check_notice,
}
