"""One Zenoh connection: whole payloads as samples (large ones in pieces), recv()
deadlines through the session's watchdog, in-band close and liveliness loss, and every
sample sealed with the connection's keys (keys.py): what does not open is dropped and
counted (`forged`). On the plant's side the incoming samples wait in a bounded ring, never
in a blocking queue: a subscriber nobody reads (an observer's, a standby's) or a flood of junk
must never stall Zenoh's receive task, which the plant's whole session shares. Part of the zenoh transport
(whose package docstring describes the protocol)."""
from __future__ import annotations

import threading
import time
from protocol.errors import FrameTooLarge, LocalProtocolError, MalformedMessage, PeerClosed, PeerTimeout
from protocol.transports.zenoh.config import zenoh_api
from protocol.transports.zenoh.keys import OVERHEAD, Keys, opened, seal
from protocol.transports.zenoh.session import ZenohSession

CHUNK = 16 * 1024       # largest sample we publish; larger payloads go in pieces
WAKE = b"w"             # attachment of the session-local wake sample (never sealed, never sent out)
RING_MIN = 128          # samples the incoming ring holds at least (a burst of pieces is 2 per 16 KiB)
LAST, CLOSE, MORE = b"d", b"c", b"m"  # kinds of sealed samples: a whole message or its last piece,
                                      # the in-band close, a piece with more to come


def _is_wake(s) -> bool:
    a = s.attachment  # read only for short samples: a sealed one never has an attachment
    return a is not None and a.to_bytes() == WAKE


class ZenohConnection:
    """One client <-> server conversation: a subscriber on the incoming key, an express
    publisher on the outgoing one, a liveliness token, and a watch on the peer's token."""

    def __init__(self, session: ZenohSession, *, in_key: str, out_key: str, token_key: str, peer: str,
                 max_frame: int, owns_session: bool, on_close=None):
        z = zenoh_api()
        self._on_close = on_close
        self._s = session
        self._owns = owns_session
        self._in_key = in_key
        self._client_side = in_key.endswith("/s2c")
        self._tx = self._rx = None  # the AEAD of each direction, set by use_keys() before any payload
        self._tx_seq = 0
        self._rx_seq = 0
        self.forged = 0  # samples dropped because they did not open with the key
        self.client_x = self.server_x = b""  # the X25519 public values the keys came from
        self.confirm = b""  # the keys' confirmation (what the listener's reply carries)
        self.peer = peer
        self._max_frame = max_frame
        self.recv_deadline: float | None = None  # of the recv() waiting now, for the watchdog
        self.woken_for: float | None = None  # the deadline the watchdog last woke us for
        self._gone: str | None = None   # why the peer is gone (liveliness), set from a zenoh thread
        self._parts: list[bytes] | None = None  # pieces of a message above CHUNK, until its last
        self.closed = False
        self._rx_lock = threading.Lock()  # guards the subscriber against undeclare from another thread
        self._tx_lock = threading.Lock()
        # The plant's side shares one session (and its receive task) among all connections: a
        # ring there, whose oldest sample goes when it is full (an authentic one lost shows as a
        # gap in the numbers and ends that connection only). A client's session is its own, so
        # Zenoh's blocking FIFO can only hold up that client, and it loses nothing.
        self._ring = max(RING_MIN, 2 * (-(-max_frame // CHUNK)) + 64)
        handler = z.handlers.FifoChannel(self._ring) if self._client_side else z.handlers.RingChannel(self._ring)
        self._sub = session.z.declare_subscriber(in_key, handler)
        self._pub = session.z.declare_publisher(out_key, express=True,
                                                congestion_control=z.CongestionControl.BLOCK)
        self._token = session.z.liveliness().declare_token(token_key)
        self._watch = None
        session.track(self)

    @property
    def session(self) -> ZenohSession:
        """The Zenoh session this connection lives in (its own on a client's side)."""
        return self._s

    @property
    def in_key(self) -> str:
        """The key expression this connection receives on."""
        return self._in_key

    def use_keys(self, keys: Keys, client_x: bytes, server_x: bytes) -> None:
        """Seal and open with the keys agreed from the public values client_x and server_x."""
        self._tx, self._rx = (keys.c2s, keys.s2c) if self._client_side else (keys.s2c, keys.c2s)
        self.client_x, self.server_x, self.confirm = client_x, server_x, keys.confirm

    # --- the peer ----------------------------------------------------------------

    def peer_subscribed(self) -> bool:
        """Whether the peer's subscriber to what we send is visible (nothing sent is lost)."""
        pub = self._pub
        return pub is not None and pub.matching_status.matching

    def watch_peer_token(self, key_expr: str, on_sample) -> None:
        """Call on_sample(sample) (on a zenoh thread) for each change of the peer's liveliness
        token at key_expr, the current one included; undeclared when the connection closes."""
        z = zenoh_api()
        self._watch = self._s.z.liveliness().declare_subscriber(
            key_expr, z.handlers.Callback(on_sample, indirect=False), history=True)

    def peer_gone(self, why: str) -> None:
        """The peer is gone (its liveliness token disappeared): wake a recv() to say so."""
        if self._gone is None and not self.closed:
            self._gone = why
            self._s.poke(self)

    def refuse(self) -> None:
        """Close without the in-band close sample: a half-made connection the listener gives
        up on, whose client may announce again and must find its s2c clean."""
        self._gone = "refused"
        self.close()

    def wake(self) -> None:
        """Publish the session-local wake sample into our own subscription (the watchdog's
        way to end a blocked recv(): it then checks its deadline, closed and gone)."""
        try:
            self._s.z.put(self._in_key, b"", attachment=WAKE, allowed_destination=zenoh_api().Locality.SESSION_LOCAL)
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
                if n <= CHUNK:  # a lockstep message: _put inlined (this runs twice per step)
                    seq = self._tx_seq
                    pub.put(seal(self._tx, seq, LAST, payload))
                    self._tx_seq = seq + 1
                else:
                    view = memoryview(payload)
                    last = (n - 1) // CHUNK * CHUNK
                    for off in range(0, last, CHUNK):
                        self._put(pub, bytes(view[off:off + CHUNK]), MORE)
                    self._put(pub, bytes(view[last:]), LAST)
            except Exception as e:
                raise PeerClosed(f"zenoh could not send ({e})", peer=self.peer) from None

    def send_piece(self, data: bytes, last: bool) -> None:
        """One piece of a message as its own sealed sample (send() cuts a long message into
        them): a message ends with its `last` piece. For a peer that streams a message out
        piece by piece, and for the tests of a peer that stops in the middle of one."""
        if len(data) > CHUNK:
            raise LocalProtocolError(f"a piece is at most {CHUNK} bytes, got {len(data)}")
        with self._tx_lock:
            if self._pub is None or self.closed or self._gone:
                raise PeerClosed(self._gone or "connection closed", peer=self.peer)
            self._put(self._pub, data, LAST if last else MORE)

    def _put(self, pub, data: bytes, kind: bytes) -> None:
        """One sealed sample (the caller holds _tx_lock)."""
        pub.put(seal(self._tx, self._tx_seq, kind, data))
        self._tx_seq += 1

    def _open(self, s) -> tuple[bytes, bytes | None]:
        """(kind, payload) of sample `s` if it is this connection's next one; (b"", None) if it
        does not open (dropped, counted); (WAKE, None) for the watchdog's wake."""
        raw = s.payload.to_bytes()
        if len(raw) < OVERHEAD:  # too short to be sealed: the session-local wake (empty), or junk
            return (WAKE, None) if not raw and _is_wake(s) else (b"", self._forged())
        got = opened(self._rx, raw, self._rx_seq) if len(raw) <= CHUNK + OVERHEAD else None
        if got is None:
            return b"", self._forged()
        seq, kind, data = got
        if seq != self._rx_seq:  # authentic, but samples before it are gone (the ring overflowed)
            self._gone = (f"{seq - self._rx_seq} samples of this connection were lost (the reader fell "
                          f"more than {self._ring} samples behind, or a flood on its key pushed them out)")
            raise PeerClosed(self._gone, peer=self.peer)
        self._rx_seq = seq + 1
        return kind, data

    def _forged(self) -> None:
        self.forged += 1
        return None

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
                self.recv_deadline = deadline
                if deadline < self._s.next_check:
                    self._s.poke()
                try:
                    s = sub.recv()  # GIL released; the watchdog or the peer wakes us
                except Exception:
                    raise PeerClosed("the zenoh session was closed", peer=self.peer) from None
                finally:
                    self.recv_deadline = None
            tag, data = self._open(s)
            if tag == LAST:  # a whole message, or the last piece of one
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

    def wait_receivers(self, timeout: float) -> bool:
        """Wait up to `timeout` for a recv() on another thread to leave (its zenoh calls done)."""
        if not self._rx_lock.acquire(timeout=timeout):
            return False
        self._rx_lock.release()
        return True

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self._tx_lock.acquire(blocking=False):
            try:
                pub, self._pub = self._pub, None
                if pub is not None:
                    if self._gone is None and self._tx is not None:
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
            self.wake()  # a recv() on another thread: it wakes, sees closed, cleans up
        self._s.untrack(self)
        if self._on_close is not None:
            self._on_close()
        if self._owns:
            self._s.close()
