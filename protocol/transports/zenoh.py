"""Zenoh transport (eclipse-zenoh 1.x): whole payloads as Zenoh samples, no framing.

Embedded by default: the plant's listener opens a Zenoh session in peer mode that listens
on tcp/HOST:PORT only (multicast and gossip scouting off); each controller opens its own
peer session that connects there and listens nowhere. A Zenoh JSON5 file
(`zenoh_config=PATH`, else $PANTOCOSIM_ZENOH_CONFIG) replaces those defaults for routers, other hosts, TLS or
user/password. docs/zenoh.md has the design, the measurements behind it and the pitfalls.

Key expressions, all under one prefix P = pantocosim/<PORT> (PORT from the endpoint;
`zenoh_prefix=` overrides it; Zenoh's own `namespace` setting isolates whole networks):

    P/accept                 queryable of the listener: a client's announce {v, cid, zid}
    P/<cid>/c2s              client -> server payloads (one sample per message)
    P/<cid>/s2c              server -> client payloads
    P/<cid>/alive/client     liveliness token of the client's connection
    P/<cid>/alive/plant      liveliness token of the server's side of that connection

<cid> is a random 64-bit id chosen by the client. The client declares its s2c
subscriber, its token and its watch on the plant token *before* it announces itself,
and repeats the announce until the listener replies; the listener declares the c2s
subscriber, the s2c publisher and its token, checks that its publisher is matched and
the client's token is alive, and only then replies. The client returns only once its own
publisher is matched and the plant's token is seen, so neither side's first message can
be published into the void.

Deadlines: recv() blocks in the subscriber's channel (no GIL held, no polling) after it
registered its deadline with the session's watchdog thread; when a deadline passes, the
watchdog publishes a session-local wake sample (empty payload, attachment b"w") into
that connection's own subscription and recv() raises PeerTimeout. A peer that dies (its
liveliness token disappears: process killed, link lost) or closes (an in-band close
sample, attachment b"c") wakes the receiver the same way: PeerClosed, after any message
that arrived before it. Payloads above 16 KiB go as several samples (attachment b"m" on
all but the last): the low-latency Zenoh transport has no fragmentation and was measured
to drop single samples of 40 KiB and more.
"""
from __future__ import annotations

import atexit
import os
import re
import socket
import threading
import time
import weakref
from pathlib import Path

import msgpack

from ..endpoints import Endpoint
from ..errors import (
    ConfigError, ConnectError, FrameTooLarge, LocalProtocolError, MalformedMessage, PeerClosed, PeerTimeout,
)
from ..framing import DEFAULT_MAX_FRAME

# Every runtime task on one app worker thread: fewer threads to hand a message between on
# one CPU. Measured (docs/zenoh.md) against the notes' "(rx: (worker_threads: 1), acc:
# (handover: app), net: (handover: app))": raw ping-pong p50 39 vs 50 µs, lockstep p50 102
# vs 111 µs and +11 % steps/s. Read by zenoh once per process, when the first session
# opens; an explicit ZENOH_RUNTIME wins.
LOW_LATENCY_RUNTIME = ("(app: (worker_threads: 1), rx: (handover: app), tx: (handover: app), "
                       "acc: (handover: app), net: (handover: app))")
NOTES_RUNTIME = "(rx: (worker_threads: 1), acc: (handover: app), net: (handover: app))"

CHUNK = 16 * 1024       # largest sample we publish; larger payloads go in pieces
WAKE, CLOSE, MORE = b"w", b"c", b"m"  # attachments of our control samples
ANNOUNCE_VERSION = 1
CONFIG_ENV = "PANTOCOSIM_ZENOH_CONFIG"  # default for zenoh_config=, inherited by spawned controllers
_ACCEPT_MATCH_WAIT = 2.0   # s the listener waits for a fresh client's subscriber to be visible
_CONNECT_RETRY = 0.005     # s between two announces that nobody answered

_zenoh = None
_sessions: "weakref.WeakSet[_Session]" = weakref.WeakSet()


def _z():
    """Import zenoh lazily (tcp and memory runs never pay for it)."""
    global _zenoh
    if _zenoh is None:
        try:
            import zenoh
        except ImportError as e:  # pragma: no cover - it is a hard dependency
            raise ConfigError(f"the zenoh transport needs eclipse-zenoh 1.x: pip install eclipse-zenoh ({e})") from None
        _zenoh = zenoh
    return _zenoh


def _locator(host: str, port: int) -> str:
    return f"tcp/[{host}]:{port}" if ":" in host else f"tcp/{host}:{port}"


def _free_port(host: str) -> int:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def make_config(*, listen: list[str] | None = None, connect: list[str] | None = None,
                config_file: str | Path | None = None, low_latency: bool = True):
    """The Zenoh config of one side. Without a file: peer mode, no scouting, exactly the
    given listen/connect locators, the low-latency transport. With a file: the file as
    written, plus our locator where the file names none for that side."""
    z = _z()
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"zenoh config {path}: no such file")
        try:
            conf = z.Config.from_file(str(path))
        except Exception as e:  # zenoh.ZError with the parser's message
            raise ConfigError(f"zenoh config {path}: {e}") from None
        if listen is not None and isinstance(_get(conf, "listen/endpoints"), dict):  # unset: per-mode defaults
            _set(conf, "listen/endpoints", listen)
        if connect is not None and not _get(conf, "connect/endpoints"):
            _set(conf, "connect/endpoints", connect)
        return conf
    if "ZENOH_RUNTIME" not in os.environ:
        os.environ["ZENOH_RUNTIME"] = LOW_LATENCY_RUNTIME
    conf = z.Config()
    _set(conf, "mode", "peer")
    _set(conf, "scouting/multicast/enabled", False)  # default on: UDP 224.0.0.224:7446
    _set(conf, "scouting/gossip/enabled", False)
    _set(conf, "listen/endpoints", listen or [])     # default for a peer: tcp/[::]:0, every interface
    _set(conf, "connect/endpoints", connect or [])
    # A controller started before its plant: retry the link quickly (default: 1 s, growing).
    _set(conf, "connect/retry", {"period_init_ms": 20, "period_max_ms": 250, "period_increase_factor": 1.5})
    # open() would wait for the peer's declarations, and stalled 0.5 s in ~1 of 5 opens doing
    # so; the announce loop of connect() already waits for exactly what it needs.
    _set(conf, "open/return_conditions/declares", False)
    if low_latency:
        _set(conf, "transport/unicast/lowlatency", True)
        _set(conf, "transport/unicast/qos/enabled", False)  # open() fails with both on
    return conf


def _tidy(e: Exception) -> str:
    """A zenoh error without the Rust source locations it carries."""
    return re.sub(r"\s+at /\S+?\.rs:\d+\.?", "", str(e)).strip()


def _get(conf, key):
    import json
    try:
        return json.loads(conf.get_json(key))
    except Exception:
        return None


def _set(conf, key, value) -> None:
    import json
    conf.insert_json5(key, json.dumps(value))


# --- one Zenoh session and its watchdog ---------------------------------------------


class _Session:
    """A zenoh.Session plus the watchdog thread that enforces recv deadlines and turns
    liveliness losses into wake-ups. Shared by a listener's connections; a client has one
    per connection."""

    def __init__(self, conf, what: str):
        try:
            self.z = _z().open(conf)
        except Exception as e:
            raise ConnectError(f"{what}: {_tidy(e)}") from None
        self.zid = str(self.z.zid())
        self._cond = threading.Condition(threading.Lock())
        self._conns: set[ZenohConnection] = set()
        self._wake: list[ZenohConnection] = []
        self._stopped = False
        self.next_check = float("inf")  # when the watchdog will look next (read lock-free)
        self._thread = threading.Thread(target=self._watch, name="pantocosim-zenoh-watchdog", daemon=True)
        self._thread.start()
        _sessions.add(self)

    # The watchdog only waits on a Python condition and publishes session-local samples:
    # it is never inside a blocking zenoh call, so it cannot hang the interpreter's exit.
    def _watch(self) -> None:
        cond = self._cond
        with cond:
            while not self._stopped:
                self.next_check = float("inf")  # registrations made during the scan poke us
                now = time.monotonic()
                due, nxt = self._wake, float("inf")
                self._wake = []
                for c in self._conns:
                    d = c._deadline
                    if d is None or d == c._woken_for:  # not waiting, or already woken for it
                        continue
                    if d <= now:
                        c._woken_for = d
                        due.append(c)
                    elif d < nxt:
                        nxt = d
                if due:
                    cond.release()
                    try:
                        for c in due:
                            c._wake()
                    finally:
                        cond.acquire()
                    continue  # rescan: time has passed
                self.next_check = nxt
                cond.wait(None if nxt == float("inf") else nxt - now)

    def poke(self, conn: "ZenohConnection | None" = None) -> None:
        with self._cond:
            if conn is not None:
                self._wake.append(conn)
            self._cond.notify()

    def track(self, conn: "ZenohConnection") -> None:
        with self._cond:
            self._conns.add(conn)

    def untrack(self, conn: "ZenohConnection") -> None:
        with self._cond:
            self._conns.discard(conn)

    def close(self) -> None:
        with self._cond:
            if self._stopped:
                return
            self._stopped = True
            conns = list(self._conns)
            self._cond.notify()
        for c in conns:
            c.close()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        try:
            self.z.close()  # also unblocks any recv() still waiting in this session
        except Exception:
            pass


@atexit.register
def _close_all() -> None:
    """Sessions left open at exit: close them while the interpreter is still whole, so no
    thread is left inside a zenoh call during finalisation."""
    for s in list(_sessions):
        s.close()


# --- one connection ------------------------------------------------------------------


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
                    pub.put(payload)
                else:
                    view = memoryview(payload)
                    last = (n - 1) // CHUNK * CHUNK
                    for off in range(0, last, CHUNK):
                        pub.put(bytes(view[off:off + CHUNK]), attachment=MORE)
                    pub.put(bytes(view[last:]))
            except Exception as e:
                raise PeerClosed(f"zenoh could not send ({e})", peer=self.peer) from None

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
            att = s.attachment
            if att is None:  # a whole message, or the last piece of one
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
            tag = att.to_bytes()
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
            # WAKE (or anything unknown): loop; the checks above decide whether to raise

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
                    if self._gone is None:
                        try:  # in band, so it arrives after everything we sent
                            pub.put(b"", attachment=CLOSE)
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


# --- server side ---------------------------------------------------------------------


class ZenohListener:
    """Accepts controllers: answers announces on P/accept with one ZenohConnection each."""

    def __init__(self, endpoint: Endpoint, *, max_frame: int = DEFAULT_MAX_FRAME,
                 zenoh_config: str | Path | None = None, zenoh_prefix: str | None = None):
        z = _z()
        self._max_frame = max_frame
        zenoh_config = zenoh_config or os.environ.get(CONFIG_ENV) or None
        pick = endpoint.port == 0
        attempts = 5 if pick else 1
        for attempt in range(attempts):
            port = _free_port(endpoint.host) if pick else endpoint.port
            conf = make_config(listen=[_locator(endpoint.host, port)], config_file=zenoh_config)
            try:
                self._s = _Session(conf, f"cannot listen on {Endpoint('zenoh', endpoint.host, port)}")
                break
            except ConnectError:
                if attempt == attempts - 1:
                    raise
        self.endpoint = Endpoint("zenoh", endpoint.host, port)
        self.address = str(self.endpoint)
        # What the session really listens on (a config file may name other interfaces than
        # the endpoint's HOST): for a bind check that cannot be fooled by the file.
        listening = _get(conf, "listen/endpoints")
        self.locators: list[str] = listening if isinstance(listening, list) else [_locator(endpoint.host, port)]
        self.prefix = zenoh_prefix or f"pantocosim/{port}"
        self._cond = threading.Condition()
        self._pending: list = []
        self._closed = False
        self._conns: dict[str, ZenohConnection] = {}
        self._alive: set[str] = set()
        zs = self._s.z
        # Callbacks run on zenoh's own thread (indirect=False): the default (indirect) starts a
        # non-daemon Python thread per callback, and those kept the interpreter from exiting.
        self._live_sub = zs.liveliness().declare_subscriber(
            f"{self.prefix}/*/alive/client", z.handlers.Callback(self._on_liveliness, indirect=False), history=True)
        self._qbl = zs.declare_queryable(f"{self.prefix}/accept",
                                         z.handlers.Callback(self._on_query, indirect=False))

    # Both callbacks run on a zenoh thread: they only record and notify.
    def _on_liveliness(self, sample) -> None:
        cid = str(sample.key_expr).split("/")[-3]
        with self._cond:
            if sample.kind == _z().SampleKind.PUT:
                self._alive.add(cid)
                self._cond.notify_all()
                return
            self._alive.discard(cid)
            conn = self._conns.get(cid)
        if conn is not None:
            conn._peer_gone("peer lost (its zenoh liveliness token disappeared: process ended or link down)")

    def _on_query(self, query) -> None:
        with self._cond:
            if self._closed:
                query.drop()
                return
            self._pending.append(query)
            self._cond.notify_all()

    def accept(self, timeout: float) -> ZenohConnection:
        deadline = time.monotonic() + timeout
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending or self._closed, max(0.0, deadline - time.monotonic()))
                if self._closed:
                    raise PeerClosed("listener closed", peer=self.address)
                if not self._pending:
                    raise PeerTimeout(f"no connection within {timeout:g} s", peer=self.address)
                query = self._pending.pop(0)
            conn = self._answer(query)
            if conn is not None:
                return conn

    def _answer(self, query) -> ZenohConnection | None:
        try:
            try:
                hello = msgpack.unpackb(query.payload.to_bytes() if query.payload is not None else b"\xc0")
                cid, zid = hello["cid"], str(hello.get("zid", "?"))
                if not (isinstance(cid, str) and 8 <= len(cid) <= 64 and cid.isalnum()):
                    raise ValueError(cid)
            except Exception:
                _reply_err(query, "malformed announce: expected a msgpack map with a 'cid'")
                return None
            with self._cond:
                known = self._conns.get(cid)
            if known is not None:  # the client repeated its announce: same answer again
                _reply(query, self.prefix, cid, self._s.zid)
                return None

            def forget() -> None:
                with self._cond:
                    self._conns.pop(cid, None)
            try:
                conn = ZenohConnection(self._s, in_key=f"{self.prefix}/{cid}/c2s",
                                       out_key=f"{self.prefix}/{cid}/s2c", token_key=f"{self.prefix}/{cid}/alive/plant",
                                       peer=f"zenoh peer {zid[:8]} (conn {cid})", max_frame=self._max_frame,
                                       owns_session=False, on_close=forget)
            except Exception as e:  # the session is closing under us
                _reply_err(query, f"the plant could not open the connection: {e}")
                return None
            end = time.monotonic() + _ACCEPT_MATCH_WAIT
            with self._cond:
                self._cond.wait_for(lambda: cid in self._alive or self._closed, _ACCEPT_MATCH_WAIT)
                alive = cid in self._alive
                if alive:
                    self._conns[cid] = conn
            matched = alive and _wait_matched(conn._pub, end)
            if not matched:
                conn._gone = "refused"  # closes without the in-band close sample: the client
                conn.close()            # may announce again, and its s2c must stay clean
                _reply_err(query, "the client's subscriber or liveliness token is not visible to the plant")
                return None
            _reply(query, self.prefix, cid, self._s.zid)
            return conn
        finally:
            query.drop()

    def close(self) -> None:
        with self._cond:
            if self._closed:
                return
            self._closed = True
            pending, self._pending = self._pending, []
            conns = list(self._conns.values())
            self._cond.notify_all()
        for q in pending:
            q.drop()
        for obj in (self._qbl, self._live_sub):
            try:
                obj.undeclare()
            except Exception:
                pass
        for c in conns:
            c.close()
        self._s.close()



def _reply(query, prefix: str, cid: str, zid: str) -> None:
    try:
        query.reply(f"{prefix}/accept", msgpack.packb({"v": ANNOUNCE_VERSION, "cid": cid, "zid": zid}))
    except Exception:
        pass  # the client gave up on this announce; it repeats it


def _reply_err(query, why: str) -> None:
    try:
        query.reply_err(why.encode())
    except Exception:
        pass


def _wait_matched(pub, end: float) -> bool:
    while True:
        if pub.matching_status.matching:
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.001)


# --- client side ---------------------------------------------------------------------


def connect(endpoint: Endpoint, timeout: float, *, max_frame: int = DEFAULT_MAX_FRAME,
            zenoh_config: str | Path | None = None, zenoh_prefix: str | None = None) -> ZenohConnection:
    """Open a session to the plant and announce ourselves until it answers (the plant may
    still be starting), all within `timeout`."""
    z = _z()
    deadline = time.monotonic() + timeout
    zenoh_config = zenoh_config or os.environ.get(CONFIG_ENV) or None
    prefix = zenoh_prefix or f"pantocosim/{endpoint.port}"
    conf = make_config(connect=[_locator(endpoint.host, endpoint.port)], config_file=zenoh_config)
    session = _Session(conf, f"cannot connect to {endpoint}")
    cid = os.urandom(8).hex()
    conn = None
    try:
        conn = ZenohConnection(session, in_key=f"{prefix}/{cid}/s2c", out_key=f"{prefix}/{cid}/c2s",
                               token_key=f"{prefix}/{cid}/alive/client", peer=f"server {endpoint}",
                               max_frame=max_frame, owns_session=True)
        seen = threading.Event()
        up = []  # non-empty once connect() returns

        def on_plant_token(sample) -> None:
            if sample.kind == z.SampleKind.PUT:
                seen.set()
            elif up:
                conn._peer_gone("plant lost (its zenoh liveliness token disappeared: process ended, "
                                "link down or connection closed)")
            else:  # the plant dropped a half-made connection: announce again
                seen.clear()
        conn._watch = session.z.liveliness().declare_subscriber(
            f"{prefix}/{cid}/alive/plant", z.handlers.Callback(on_plant_token, indirect=False), history=True)
        announce = msgpack.packb({"v": ANNOUNCE_VERSION, "cid": cid, "zid": session.zid})
        why = "no pantocosim plant answered"
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                z_info = session.z.info
                if not (z_info.peers_zid() or z_info.routers_zid()):
                    raise ConnectError(f"cannot connect to {endpoint} within {timeout:g} s: no zenoh link came up "
                                       "(nothing listens there, or it refused this session: check the zenoh "
                                       "config, user/password, TLS); is the plant server running?")
                raise ConnectError(f"cannot connect to {endpoint} within {timeout:g} s: the zenoh link is up but "
                                   f"{why} on {prefix}/accept; is the plant server running and is the port right?")
            answer = None
            for reply in session.z.get(f"{prefix}/accept", payload=announce, timeout=min(remaining, 2.0),
                                       consolidation=z.ConsolidationMode.NONE):
                if reply.ok is not None:
                    try:
                        answer = msgpack.unpackb(reply.ok.payload.to_bytes())
                    except Exception:
                        answer = None
                    if isinstance(answer, dict) and answer.get("cid") == cid:
                        break
                    answer = None
                elif reply.err is not None and reply.err.payload is not None:
                    why = f"the plant refused: {reply.err.payload.to_bytes().decode(errors='replace')}"
            if answer is not None:
                break
            time.sleep(min(_CONNECT_RETRY, max(0.0, deadline - time.monotonic())))
        if not (_wait_matched(conn._pub, deadline) and seen.wait(max(0.0, deadline - time.monotonic()))):
            raise ConnectError(f"{endpoint}: the plant answered, but its subscriber or liveliness token "
                               f"did not become visible within {timeout:g} s")
        conn.peer = f"server {endpoint} (zenoh {str(answer.get('zid', '?'))[:8]})"
        up.append(True)
        return conn
    except BaseException:
        if conn is not None:
            conn.close()
        else:
            session.close()
        raise
