"""Zenoh transport (eclipse-zenoh 1.x): whole payloads as Zenoh samples, no framing.

Embedded by default: the plant's listener opens a Zenoh session in peer mode that listens
on tcp/HOST:PORT only (multicast and gossip scouting off); each controller opens its own
peer session that connects there and listens nowhere. A Zenoh JSON5 file
(`zenoh_config=PATH`, else $PANTOCOSIM_ZENOH_CONFIG) replaces those defaults for routers, other hosts, TLS or
user/password. docs/zenoh.md has the design, the measurements behind it and the pitfalls.

Key expressions, all under one prefix P = pantocosim/<PORT> (PORT from the endpoint;
`zenoh_prefix=` overrides it; Zenoh's own `namespace` setting isolates whole networks):

    P/accept                 queryable of the listener: a client's announce {v, cid, zid, x}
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
sample, kind c) wakes the receiver the same way: PeerClosed, after any message
that arrived before it. Payloads above 16 KiB go as several samples (kind m on
all but the last): the low-latency Zenoh transport has no fragmentation and was measured
to drop single samples of 40 KiB and more. Every sample of a connection is sealed with a
key the announce and its reply agree (X25519, keys.py): a session that did not make the
connection can read it but not speak in it (SPEC §2.3).

The code, by idea: config.py builds the config (defaults, file, runtime settings),
session.py holds a session and its watchdog, keys.py the connection key and the seal,
link.py one connection (pieces, deadlines, liveliness); this file the handshake
(ZenohListener, connect).
"""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import msgpack

from protocol.endpoints import Endpoint
from protocol.errors import ConnectError, PeerClosed, PeerTimeout
from protocol.framing import DEFAULT_MAX_FRAME
# Re-exported: tests and bench/ reach these through this module.
from protocol.transports.zenoh.config import CONFIG_ENV, _free_port, _get, _locator, _z, make_config
from protocol.transports.zenoh.keys import Ephemeral
from protocol.transports.zenoh.link import ZenohConnection
from protocol.transports.zenoh.session import _Session

ANNOUNCE_VERSION = 2  # 2: the announce and its reply carry X25519 public values ("x"), samples are sealed
_ACCEPT_MATCH_WAIT = 2.0   # s the listener waits for a fresh client's subscriber to be visible
_CONNECT_RETRY = 0.005     # s between two announces that nobody answered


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
        # ...and where it links out to (routers, other peers): the way in of the router set-up.
        connecting = _get(conf, "connect/endpoints")
        self.connects: list[str] = [c for c in connecting if isinstance(c, str)] if isinstance(connecting, list) else []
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
                cid, zid, client_x = hello["cid"], str(hello.get("zid", "?")), hello.get("x")
                if not (isinstance(cid, str) and 8 <= len(cid) <= 64 and cid.isalnum()):
                    raise ValueError(cid)
            except Exception:
                _reply_err(query, "malformed announce: expected a msgpack map with a 'cid'")
                return None
            if hello.get("v") != ANNOUNCE_VERSION or not (isinstance(client_x, bytes) and len(client_x) == 32):
                _reply_err(query, f"announce version {hello.get('v')!r} without a 32-byte 'x': this plant speaks "
                                  f"version {ANNOUNCE_VERSION} (sealed connections, SPEC §2.3); update the client")
                return None
            with self._cond:
                known = self._conns.get(cid)
            if known is not None:  # the client repeated its announce: same answer again, to it only
                if known._client_x != client_x:
                    _reply_err(query, "this connection id is in use")
                else:
                    _reply(query, self.prefix, cid, self._s.zid, known._server_x)
                return None
            mine = Ephemeral()

            def forget() -> None:
                with self._cond:
                    self._conns.pop(cid, None)
            try:
                conn = ZenohConnection(self._s, in_key=f"{self.prefix}/{cid}/c2s",
                                       out_key=f"{self.prefix}/{cid}/s2c", token_key=f"{self.prefix}/{cid}/alive/plant",
                                       peer=f"zenoh peer {zid[:8]} (conn {cid})", max_frame=self._max_frame,
                                       owns_session=False, on_close=forget)
                conn.key = mine.key(client_x, cid, client_x, mine.public)
                conn._client_x, conn._server_x = client_x, mine.public
            except Exception as e:  # the session is closing under us, or a bad public value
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
            _reply(query, self.prefix, cid, self._s.zid, mine.public)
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



def _reply(query, prefix: str, cid: str, zid: str, server_x: bytes) -> None:
    try:
        query.reply(f"{prefix}/accept", msgpack.packb({"v": ANNOUNCE_VERSION, "cid": cid, "zid": zid,
                                                       "x": server_x}))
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
        mine = Ephemeral()
        announce = msgpack.packb({"v": ANNOUNCE_VERSION, "cid": cid, "zid": session.zid, "x": mine.public})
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
                try:
                    conn.key = mine.key(answer.get("x"), cid, mine.public, answer.get("x"))
                    conn._client_x, conn._server_x = mine.public, answer["x"]
                except ValueError as e:
                    raise ConnectError(f"{endpoint}: the plant's reply cannot be used ({e}); is it a "
                                       f"pantocosim plant of announce version {ANNOUNCE_VERSION}?") from None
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
