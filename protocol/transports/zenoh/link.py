"""One Zenoh connection: whole payloads as samples (large ones in pieces), recv()
deadlines through the session's watchdog, in-band close and liveliness loss, and every
sample sealed with the connection's key (keys.py): what does not open is dropped and
counted (`forged`). Part of the zenoh transport (listener.py, whose docstring describes the
protocol)."""
from __future__ import annotations

import threading
import time
from protocol.errors import FrameTooLarge, LocalProtocolError, MalformedMessage, PeerClosed, PeerTimeout
from protocol.transports.zenoh.config import _z
from protocol.transports.zenoh.keys import opened, seal
from protocol.transports.zenoh.session import _Session

CHUNK = 16 * 1024       # largest sample we publish; larger payloads go in pieces
WAKE = b"w"             # attachment of the session-local wake sample (never sealed, never sent out)
LAST, CLOSE, MORE = b"d", b"c", b"m"  # kinds of sealed samples: a whole message or its last piece,
                                      # the in-band close, a piece with more to come


class ZenohConnection:
    """One client <-> server conversation: a subscriber on the incoming key, an express
    publisher on the outgoing one, a liveliness token, and a watch on the peer's token."""

    def __init__(self, session: _Session, *, in_key: str, out_key: str, token_key: str, peer: str,
                 max_frame: int, owns_session: bool, on_close=None):
        z = _z()
        self._on_close = on_close
        self._s = session
        self._owns = owns_session
        self._in_key = in_key
        self._tx_dir, self._rx_dir = (b"c", b"s") if in_key.endswith("/s2c") else (b"s", b"c")
        self.key: bytes | None = None  # set once agreed (the announce and its reply), before any payload
        self._tx_seq = 0
        self._rx_seq = 0
        self.forged = 0  # samples dropped because they did not open with the key
        self._client_x = self._server_x = b""  # the public values the key came from (listener side)
        self.peer = peer
        self._max_frame = max_frame
        self._deadline: float | None = None  # of the recv() waiting now, for the watchdog
        self._woken_for: float | None = None  # the deadline the watchdog last woke us for
        self._gone: str | None = None   # why the peer is gone (liveliness), set from a zenoh thread
        self._parts: list[bytes] | None = None  # pieces of a message above CHUNK, until its last
        self.closed = False
        self._rx_lock = threading.Lock()  # guards the subscriber against undeclare from another thread
        self._tx_lock = threading.Lock()
        self._sub = session.z.declare_subscriber(in_key)
        self._pub = session.z.declare_publisher(out_key, express=True,
                                                congestion_control=z.CongestionControl.BLOCK)
        self._token = session.z.liveliness().declare_token(token_key)
        self._watch = None
        session.track(self)

    # --- the peer ----------------------------------------------------------------

    def _peer_gone(self, why: str) -> None:
        if self._gone is None and not self.closed:
            self._gone = why
            self._s.poke(self)

    def _wake(self) -> None:
        try:
            self._s.z.put(self._in_key, b"", attachment=WAKE, allowed_destination=_z().Locality.SESSION_LOCAL)
        except Exception:
            pass  # the session is closing: recv() is being unblocked anyway

    # --- the Connection interface ---------------------------------------------------

    def send(self, payload: bytes) -> None:
        n = len(payload)
        if n > self._max_frame:
            raise LocalProtocolError(f"refusing to send a {n}-byte message: the limit is {self._max_frame} bytes")
        if self.closed or self._gone:
            raise PeerClosed(self._gone or "connection closed", peer=self.peer)
        with self._tx_lock:
            pub = self._pub
            if pub is None:
                raise PeerClosed("connection closed", peer=self.peer)
            try:
                if n <= CHUNK:
                    self._put(pub, payload, LAST)
                else:
                    view = memoryview(payload)
                    last = (n - 1) // CHUNK * CHUNK
                    for off in range(0, last, CHUNK):
                        self._put(pub, bytes(view[off:off + CHUNK]), MORE)
                    self._put(pub, bytes(view[last:]), LAST)
            except Exception as e:
                raise PeerClosed(f"zenoh could not send ({e})", peer=self.peer) from None

    def _put(self, pub, data: bytes, kind: bytes) -> None:
        """One sealed sample (the caller holds _tx_lock)."""
        pub.put(data, attachment=seal(self.key, self._tx_dir, kind, self._tx_seq, data))
        self._tx_seq += 1

    def _open(self, s) -> bytes | None:
        """The kind of sample `s` if it is this connection's next one, else None (dropped)."""
        att = s.attachment
        if att is None:
            self.forged += 1
            return None
        att = att.to_bytes()
        if att == WAKE:
            return WAKE
        kind = opened(self.key, self._rx_dir, att, s.payload.to_bytes(), self._rx_seq)
        if kind is None:
            self.forged += 1
            return None
        self._rx_seq += 1
        return kind

    def recv(self, timeout: float) -> bytes:
        with self._rx_lock:
            sub = self._sub
            if sub is None:
                raise PeerClosed(self._gone or "connection closed", peer=self.peer)
            try:
                return self._recv(sub, timeout)
            except (PeerClosed, FrameTooLarge):
                self._release_sub()
                raise

    def _recv(self, sub, timeout: float) -> bytes:
        deadline = None
        while True:
            s = sub.try_recv()
            if s is None:
                if self._gone:
                    raise PeerClosed(self._gone, peer=self.peer)
                if self.closed:
                    raise PeerClosed("connection closed", peer=self.peer)
                now = time.monotonic()
                if deadline is None:
                    deadline = now + timeout
                if now >= deadline:
                    raise PeerTimeout(self._timeout_message(timeout), peer=self.peer)
                self._deadline = deadline
                if deadline < self._s.next_check:
                    self._s.poke()
                try:
                    s = sub.recv()  # GIL released; the watchdog or the peer wakes us
                except Exception:
                    raise PeerClosed("the zenoh session was closed", peer=self.peer) from None
                finally:
                    self._deadline = None
            tag = self._open(s)
            if tag == LAST:  # a whole message, or the last piece of one
                data = s.payload.to_bytes()
                parts = self._parts
                if parts is None:
                    if not data:
                        raise MalformedMessage("empty message: every sample carries one message")
                    if len(data) > self._max_frame:
                        raise FrameTooLarge(f"peer sent a {len(data)}-byte message; the limit is "
                                            f"{self._max_frame} bytes")
                    return data
                self._add_piece(data)
                self._parts = None
                parts.append(data)
                return b"".join(parts)
            if tag == MORE:
                data = s.payload.to_bytes()
                self._add_piece(data)
                if self._parts is None:
                    self._parts = []
                self._parts.append(data)
            elif tag == CLOSE:
                pending = self._pending()
                self._gone = "peer closed the connection" + (
                    f" in the middle of a message ({pending} bytes pending)" if pending else "")
                raise PeerClosed(self._gone, peer=self.peer)
            # WAKE, or a sample that did not open: loop; the checks above decide whether to raise

    def _pending(self) -> int:
        return sum(map(len, self._parts)) if self._parts else 0

    def _add_piece(self, data: bytes) -> None:
        """Check a piece of a multi-sample message against the size limit before keeping it."""
        if self._pending() + len(data) > self._max_frame:
            self._parts = None
            raise FrameTooLarge(f"peer sent a message of more than {self._max_frame} bytes (the limit)")

    def _timeout_message(self, timeout: float) -> str:
        pending = self._pending()
        tail = f"; {pending} bytes of an unfinished message are pending (slow or stuck peer)" if pending else ""
        return f"no complete message within {timeout:g} s{tail}"

    def _release_sub(self) -> None:
        """Undeclare the subscriber; only from a thread that holds _rx_lock or when no
        thread does (zenoh-python refuses an undeclare while recv() borrows it)."""
        sub, self._sub = self._sub, None
        if sub is not None:
            try:
                sub.undeclare()
            except Exception:
                pass

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self._tx_lock.acquire(blocking=False):
            try:
                pub, self._pub = self._pub, None
                if pub is not None:
                    if self._gone is None and self.key is not None:
                        try:  # in band, so it arrives after everything we sent
                            self._put(pub, b"", CLOSE)
                        except Exception:
                            pass
                    try:
                        pub.undeclare()
                    except Exception:
                        pass
            finally:
                self._tx_lock.release()
        for attr in ("_token", "_watch"):
            obj = getattr(self, attr)
            setattr(self, attr, None)
            if obj is not None:
                try:
                    obj.undeclare()
                except Exception:
                    pass
        if self._rx_lock.acquire(blocking=False):
            try:
                self._release_sub()
            finally:
                self._rx_lock.release()
        else:
            self._wake()  # a recv() on another thread: it wakes, sees closed, cleans up
        self._s.untrack(self)
        if self._on_close is not None:
            self._on_close()
        if self._owns:
            self._s.close()
