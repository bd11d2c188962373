"""raw+tcp://HOST:PORT: the plant side of Simulink's TCP/IP blocks, as an adapter at the edge.

The raw peer exchanges bare numbers (protocol/raw_format.py) and has no handshake, no step
index, no BYE. RawConnection speaks the protocol's part for it, so the serving loop sees an
ordinary controller: to the server's SERVER_HELLO it answers a HELLO (controller, the
configured name, the HMAC of the nonce when the plant has a token), from WELCOME it learns
n_y and n_u, a STATE becomes a frame of measurements, the frame of controls that comes back
becomes that step's CONTROL; BYE, ERROR and REJECT close the socket(s). Deadlines are the
server's: recv(timeout) waits for the controls frame that long.

Per step k, with first = "plant" (the default; a Receive block before a Send block): the
measurements of step k go out, the controls of step k come back. With first = "controller"
(the block sends, then receives): the frame read before the measurements of step k go out
is the control of step k (computed from step k - 1); `initial_control`, when given, replaces
the block's first frame, sent before it had seen any measurement.

Security: the peer has no credentials. A connection from an address that is neither
loopback nor in `allow` is closed at once.
"""
from __future__ import annotations

import ipaddress
import select
import socket
import time

from ..auth import auth_tag
from ..codec import decode, encode, encode_control
from ..endpoints import Endpoint
from ..errors import ConfigError, ConnectError, ImplausibleValue, PeerClosed, PeerTimeout, WrongLength
from ..messages import PROTOCOL, Bye, Deactivate, Error, Hello, Reject, ServerHello, State, Welcome
from ..raw_format import CHECKED_STEPS, RawFormat, RawSettings, implausible
from .tcp import accept_failure

__all__ = ["RawListener", "RawConnection", "is_allowed"]


def is_allowed(host: str, allow: tuple[str, ...]) -> bool:
    """Loopback, or an address `allow` lists (an address or a network, e.g. 10.0.0.0/24)."""
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        return False
    if ip.is_loopback:
        return True
    for entry in allow:
        try:
            if ip in ipaddress.ip_network(entry, strict=False):
                return True
        except ValueError:
            continue
    return False


class _Wire:
    """The raw socket(s): exact reads with a deadline, whole writes."""

    def __init__(self, rx: socket.socket, tx: socket.socket):
        self.rx, self.tx = rx, tx
        for s in {rx, tx}:
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.settimeout(None)
        self._buf = bytearray()

    def read(self, n: int, timeout: float, peer: str, what: str) -> bytes:
        deadline = time.monotonic() + timeout
        while len(self._buf) < n:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.rx], [], [], left)[0]:
                got = f" ({len(self._buf)} of {n} bytes arrived)" if self._buf else ""
                raise PeerTimeout(f"no {what} frame within {timeout:g} s{got}", peer=peer)
            try:
                data = self.rx.recv(1 << 16)
            except OSError as e:
                raise PeerClosed(f"connection lost ({e.strerror or e})", peer=peer) from None
            if not data:
                raise PeerClosed("the raw peer closed the connection" +
                                 (f" in the middle of a frame ({len(self._buf)} bytes pending)" if self._buf
                                  else ""), peer=peer)
            self._buf += data
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def write(self, data: bytes, peer: str) -> None:
        try:
            self.tx.sendall(data)
        except OSError as e:
            raise PeerClosed(f"connection lost while sending ({e.strerror or e})", peer=peer) from None

    def close(self) -> None:
        for s in {self.rx, self.tx}:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()


class RawConnection:
    """A Connection (transports/base.py) whose far side is a raw-doubles peer."""

    def __init__(self, wire: _Wire, settings: RawSettings, token: bytes | None, peer: str):
        self._wire, self._settings, self._token = wire, settings, token
        self.peer = peer
        self.wire_tap = None      # (direction "raw-tx" | "raw-rx", bytes, step): set by the Channel's owner
        self._queue: list[bytes] = []
        self._pending: tuple[int, tuple] | None = None
        self._fmt: RawFormat | None = None
        self._limits: list[tuple] = []
        self._checked = 0  # frames of controls checked for plausibility so far
        self._first_step = True
        self.closed = False

    # --- the protocol, as the plant speaks it ---------------------------------------------
    def send(self, payload: bytes) -> None:
        if self.closed:
            raise PeerClosed("the raw connection is closed", peer=self.peer)
        m = decode(payload)
        if isinstance(m, State):
            self._pending = (m.k, m.y)
            if self._settings.first == "plant":
                self._send_measurements(m.k, m.y)
        elif isinstance(m, ServerHello):
            tag = auth_tag(self._token, m.nonce) if self._token is not None else None
            self._queue.append(encode(Hello(PROTOCOL, "controller", self._settings.name, tag)))
        elif isinstance(m, Welcome):
            self._welcome(m)
        elif isinstance(m, (Bye, Error, Reject)) or (isinstance(m, Deactivate) and m.leave):
            self.close()

    def _welcome(self, m: Welcome) -> None:
        n_u = len(m.controls)
        init = self._settings.initial_control
        if init is not None and len(init) != n_u:
            self._queue.append(encode(Error("config", f"transport.raw.initial_control has {len(init)} value(s); "
                                                      f"the plant has {n_u} control(s)")))
            return
        self._fmt = RawFormat(self._settings, len(m.measurements), n_u)
        self._limits = [(c.lo, c.hi) for c in m.controls]

    def recv(self, timeout: float) -> bytes:
        if self._queue:
            return self._queue.pop(0)
        if self._pending is None:  # nothing asked of the raw peer: only its going away can happen
            self._idle(timeout)
        k, y = self._pending
        data = self._wire.read(self._fmt.u_bytes, timeout, self.peer, f"controls (step {k})")
        self._tap("raw-rx", data, k)
        u = self._fmt.unpack_controls(data, k)
        if self._checked < CHECKED_STEPS:
            self._checked += 1
            if (why := implausible(u, self._limits)) is not None:
                order = self._settings.byte_order
                other = "little" if order == "big" else "big"
                raise ImplausibleValue(
                    f"the raw controller's frame for step {k} makes no sense: {why}. Byte order? This plant reads "
                    f"{order}-endian {self._settings.dtype} (transport.raw.byte_order = \"{order}\"); if the "
                    f"blocks send {other}-endian, set byte_order = \"{other}\" or the blocks' byte order to match",
                    peer=self.peer, step=k)
        if self._settings.first == "controller":
            if self._first_step and self._settings.initial_control is not None:
                u = tuple(float(v) for v in self._settings.initial_control)
            self._send_measurements(k, y)
        self._first_step = False
        self._pending = None
        return encode_control(k, u)

    def _send_measurements(self, k: int, y) -> None:
        if len(y) != self._fmt.n_y:
            raise WrongLength(f"STATE {k} has {len(y)} values, the raw frame {self._fmt.n_y}", step=k)
        data = self._fmt.pack_measurements(y)
        self._tap("raw-tx", data, k)
        self._wire.write(data, self.peer)

    def _idle(self, timeout: float):
        ready = select.select([self._wire.rx], [], [], max(timeout, 0.0))[0]
        if ready:
            try:
                peeked = self._wire.rx.recv(1, socket.MSG_PEEK)
            except OSError:
                peeked = b""
            if not peeked:
                raise PeerClosed("the raw peer closed the connection", peer=self.peer)
            time.sleep(min(timeout, 0.05))  # data before a STATE: it is read with the next step
        raise PeerTimeout(f"no message within {timeout:g} s", peer=self.peer)

    def _tap(self, direction: str, data: bytes, k: int) -> None:
        if self.wire_tap is not None:
            self.wire_tap(direction, data, k)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._wire.close()


class RawListener:
    """Listens on HOST:PORT (and, for connections = 2, PORT + 1 for the controls)."""

    anonymous = True  # its peers have no credentials: the server trusts a connection only once it answered

    def __init__(self, endpoint: Endpoint, settings: RawSettings, *, token: bytes | None = None):
        self.settings, self._token = settings, token
        self._socks = self._bind(endpoint)
        host, port = self._socks[0].getsockname()[:2]
        self.endpoint = Endpoint("raw+tcp", host, port)
        self.address = str(self.endpoint)
        self.locators = tuple(f"tcp/{host}:{s.getsockname()[1]}" for s in self._socks)
        self._half: socket.socket | None = None  # connections = 2: the measurements socket, awaiting its partner
        self.refused: list[str] = []

    def _bind(self, ep: Endpoint) -> list[socket.socket]:
        family = socket.AF_INET6 if ":" in ep.host else socket.AF_INET
        for _ in range(20):  # port 0 with two sockets: find a free pair PORT, PORT + 1
            socks = []
            try:
                s = socket.socket(family, socket.SOCK_STREAM)
                socks.append(s)
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind((ep.host, ep.port))
                if self.settings.connections == 2:
                    s2 = socket.socket(family, socket.SOCK_STREAM)
                    socks.append(s2)
                    s2.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                    s2.bind((ep.host, s.getsockname()[1] + 1))
            except OSError as e:
                for x in socks:
                    x.close()
                if ep.port == 0 and len(socks) == 2:
                    continue
                raise ConnectError(f"cannot listen on raw+tcp://{ep.host}:{ep.port}: {e.strerror or e}") from None
            for x in socks:
                x.listen(4)
            return socks
        raise ConnectError(f"no free pair of ports PORT, PORT + 1 on {ep.host}")

    def _accept_one(self, sock: socket.socket, timeout: float) -> socket.socket:
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            try:
                if left <= 0 or not select.select([sock], [], [], left)[0]:
                    raise PeerTimeout(f"no connection within {timeout:g} s", peer=self.address)
                conn, addr = sock.accept()
            except PeerTimeout:
                raise
            except OSError as e:
                raise accept_failure(e, self.address, timeout) from None
            except ValueError as e:  # select() on a closed socket
                raise PeerClosed(f"listener closed ({e})", peer=self.address) from None
            if is_allowed(addr[0], self.settings.allow):
                return conn
            self.refused.append(addr[0])
            conn.close()

    def accept(self, timeout: float) -> RawConnection:
        if self.settings.connections == 1:
            s = self._accept_one(self._socks[0], timeout)
            return RawConnection(_Wire(s, s), self.settings, self._token, self._describe(s))
        if self._half is None:
            self._half = self._accept_one(self._socks[0], timeout)
        ctl = self._accept_one(self._socks[1], timeout)
        y_sock, self._half = self._half, None
        return RawConnection(_Wire(ctl, y_sock), self.settings, self._token, self._describe(y_sock))

    @staticmethod
    def _describe(s: socket.socket) -> str:
        try:
            host, port = s.getpeername()[:2]
        except OSError:
            return "raw tcp peer"
        return f"raw tcp {host}:{port}"

    def close(self) -> None:
        for s in self._socks:
            s.close()
        if self._half is not None:
            self._half.close()


def settings_from(options: dict) -> RawSettings:
    raw = options.get("raw")
    if isinstance(raw, RawSettings):
        return raw
    if raw is None or isinstance(raw, dict):
        return RawSettings.from_table(raw)
    raise ConfigError(f"transport.raw must be a table, got {raw!r}")
