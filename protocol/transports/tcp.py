"""TCP transport: blocking sockets, TCP_NODELAY, one sendall per frame, buffered reads,
a deadline on every wait. Moves frames; knows nothing about messages."""
from __future__ import annotations

import errno
import socket
import struct
import time

from ..endpoints import Endpoint
from ..errors import ConnectError, OutOfResources, PeerClosed, PeerTimeout
from ..framing import DEFAULT_MAX_FRAME, FrameBuffer, frame

_RECV_CHUNK = 1 << 16
_SEND_TIMEOUT = 30.0  # s a peer may leave our send buffer full before we call it dead
_TIMEVAL = struct.Struct("@ll")
_WOULD_BLOCK = (errno.EAGAIN, errno.EWOULDBLOCK)
# accept() errors that say nothing about the listener: out of descriptors or buffers (try again
# later), or a client that left before we took its connection (try again now).
OUT_OF_RESOURCES = (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM)
_CLIENT_GONE = (errno.ECONNABORTED, errno.EPROTO, errno.EPERM, errno.EINTR)


def accept_failure(e: OSError, address: str, timeout: float):
    """The error of protocol.errors an accept() OSError stands for (shared with raw.py)."""
    if e.errno in OUT_OF_RESOURCES:
        return OutOfResources(f"cannot accept a connection: {e.strerror} (errno {errno.errorcode.get(e.errno)}; "
                              "the plant's file descriptors or buffers are used up)", peer=address)
    if e.errno in _CLIENT_GONE:
        return PeerTimeout(f"a client left before its connection was accepted ({e.strerror})", peer=address)
    return PeerClosed(f"listener closed ({e.strerror or e})", peer=address)


def _timeval(seconds: float) -> bytes:
    seconds = max(seconds, 1e-6)  # 0 would mean "no timeout" to the kernel
    whole = int(seconds)
    return _TIMEVAL.pack(whole, int((seconds - whole) * 1e6))


def _describe(addr) -> str:
    host, port = addr[0], addr[1]
    return f"tcp {'[' + host + ']' if ':' in host else host}:{port}"


class TcpConnection:
    def __init__(self, sock: socket.socket, *, max_frame: int = DEFAULT_MAX_FRAME, peer: str | None = None):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # Deadlines through SO_RCVTIMEO/SO_SNDTIMEO on a blocking socket: one syscall per
        # recv, where Python's own socket timeouts add a poll() before each one.
        sock.settimeout(None)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO, _timeval(_SEND_TIMEOUT))
        self._sock = sock
        self._buf = FrameBuffer(max_frame)
        self._max_frame = max_frame   # what we send
        self._recv_max = max_frame    # what we accept: limit_recv narrows it before authentication
        self._timeout: float | None = None
        try:
            self.peer = peer or _describe(sock.getpeername())
        except OSError:
            self.peer = peer or "tcp peer"
        self.closed = False

    def limit_recv(self, limit: int | None) -> None:
        """Accept frames of at most `limit` bytes from now on (None: the configured limit). A
        server narrows it for the handshake: a stranger's HELLO is small."""
        self._recv_max = self._buf.max_frame = self._max_frame if limit is None else min(limit, self._max_frame)

    def send(self, payload: bytes) -> None:
        n = len(payload)
        if n > self._max_frame:
            frame(payload, self._max_frame)  # raises the LocalProtocolError that says so
        try:
            self._sock.sendall(n.to_bytes(4, "big") + payload)  # protocol.framing's header, inline
        except OSError as e:
            if e.errno in _WOULD_BLOCK:
                raise PeerTimeout(f"peer has not read for {_SEND_TIMEOUT:g} s (send buffer full)",
                                  peer=self.peer) from None
            self.closed = True
            raise PeerClosed(f"connection lost while sending ({e.strerror or e})", peer=self.peer) from None

    def recv(self, timeout: float) -> bytes:
        buf = self._buf
        held = buf.pending  # a frame may be buffered already (the lockstep: rarely)
        if held:
            payload = buf.next_frame()
            if payload is not None:
                return payload
        deadline = time.monotonic() + timeout
        remaining = timeout
        while True:
            if remaining != self._timeout:  # a setsockopt only when the deadline changes
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, _timeval(remaining))
                self._timeout = remaining
            try:
                data = self._sock.recv(_RECV_CHUNK)
            except OSError as e:
                if e.errno in _WOULD_BLOCK:
                    raise PeerTimeout(self._timeout_message(timeout), peer=self.peer) from None
                self.closed = True
                raise PeerClosed(f"connection lost ({e.strerror or e})", peer=self.peer) from None
            if not data:
                self.closed = True
                raise PeerClosed("peer closed the connection" +
                                 (f" in the middle of a frame ({held} bytes pending)" if held else ""),
                                 peer=self.peer)
            # The lockstep common case: exactly one whole frame arrived; skip the buffer.
            if not held and int.from_bytes(data[:4], "big") == len(data) - 4 and 4 < len(data) <= self._recv_max + 4:
                return data[4:]
            buf.feed(data)
            payload = buf.next_frame()
            if payload is not None:
                return payload
            held = buf.pending
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise PeerTimeout(self._timeout_message(timeout), peer=self.peer)

    def fileno(self) -> int:
        """The socket's descriptor, to wait on (-1 once closed)."""
        return self._sock.fileno()

    def limit_send_buffer(self, nbytes: int) -> None:
        """Keep at most about `nbytes` queued in the kernel for this peer (Linux doubles it):
        a live view should lose old steps where they are counted, not lag behind in buffers."""
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, nbytes)
        except OSError:
            pass  # only the lag grows

    def _timeout_message(self, timeout: float) -> str:
        pending = self._buf.pending
        tail = (f"; {pending} bytes of an unfinished frame are pending (slow or stuck peer)"
                if pending else "")
        return f"no complete message within {timeout:g} s{tail}"

    def close(self) -> None:
        self.closed = True
        try:
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._sock.close()


class TcpListener:
    def __init__(self, endpoint: Endpoint, *, max_frame: int = DEFAULT_MAX_FRAME, backlog: int = 128):
        family = socket.AF_INET6 if ":" in endpoint.host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._sock.bind((endpoint.host, endpoint.port))
        except OSError as e:
            self._sock.close()
            raise ConnectError(f"cannot listen on {endpoint}: {e.strerror or e}") from None
        self._sock.listen(backlog)
        self._max_frame = max_frame
        host, port = self._sock.getsockname()[:2]
        self.endpoint = Endpoint("tcp", host, port)
        self.address = str(self.endpoint)
        self.locators = (f"tcp/[{host}]:{port}" if ":" in host else f"tcp/{host}:{port}",)

    def accept(self, timeout: float) -> TcpConnection:
        try:
            self._sock.settimeout(timeout)
            sock, _ = self._sock.accept()
        except socket.timeout:
            raise PeerTimeout(f"no connection within {timeout:g} s", peer=self.address) from None
        except OSError as e:
            raise accept_failure(e, self.address, timeout) from None
        sock.settimeout(None)
        return TcpConnection(sock, max_frame=self._max_frame)

    def close(self) -> None:
        self._sock.close()


def connect(endpoint: Endpoint, timeout: float, *, max_frame: int = DEFAULT_MAX_FRAME) -> TcpConnection:
    """Connect, retrying refused connections until the deadline (the server may still be starting)."""
    deadline = time.monotonic() + timeout
    last: OSError | None = None
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise ConnectError(not_listening(endpoint, timeout, refused=isinstance(last, ConnectionRefusedError)))
        try:
            sock = socket.create_connection((endpoint.host, endpoint.port), timeout=remaining)
        except (ConnectionRefusedError, socket.timeout) as e:
            last = e if isinstance(e, OSError) else None
            time.sleep(min(0.05, max(remaining, 0)))
            continue
        except OSError as e:
            raise ConnectError(f"cannot connect to {endpoint}: {e.strerror or e}") from None
        sock.settimeout(None)
        return TcpConnection(sock, max_frame=max_frame, peer=f"server {endpoint}")


def not_listening(endpoint: Endpoint, timeout: float, *, refused: bool) -> str:
    """Why nothing answered, in the words that are true: a refused connection means no process
    listens there any more (a served run stops listening when its steps are done)."""
    if refused:
        return (f"cannot connect to {endpoint} within {timeout:g} s: nothing listens there (connection refused): "
                "no plant server runs at that endpoint, or its run has finished (a served run stops listening "
                f"after its last step); start one with 'plant-server serve SCENARIO --endpoint {endpoint}' "
                "(--realtime 1 paces it to the wall clock, giving you time to type), or check the port")
    return (f"cannot connect to {endpoint} within {timeout:g} s: no answer (a firewall, or a host that does not "
            "route there); check the host, the port and that a plant server is running there")
