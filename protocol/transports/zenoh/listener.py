"""The plant's side of the Zenoh transport: ZenohListener answers announces with one
ZenohConnection each, never waiting on one announce (half-made connections are watched
together), and bounds what strangers can make it keep. Part of the zenoh transport (the
package docstring describes the protocol)."""
from __future__ import annotations

import os
import threading
import time
from collections import OrderedDict, deque
from pathlib import Path

import msgpack

from protocol.endpoints import Endpoint
from protocol.errors import ConnectError, PeerClosed, PeerTimeout
from protocol.framing import DEFAULT_MAX_FRAME
from protocol.transports.zenoh.announce import ANNOUNCE_VERSION, reply_err, reply_ok
from protocol.transports.zenoh.config import (CONFIG_ENV, free_port, link_targets, locator, make_config,
                                              users_file, zenoh_api)
from protocol.transports.zenoh.keys import Ephemeral, token_of_announce
from protocol.transports.zenoh.link import ZenohConnection
from protocol.transports.zenoh.session import ZenohSession

_ACCEPT_MATCH_WAIT = 2.0   # s a half-made connection may wait for its client's subscriber and token
_HALF_OPEN = 64            # half-made connections at once; a new announce beyond that drops the oldest
_PENDING = 256             # announces queued for accept(); beyond that the oldest is dropped
_ALIVE = 65536             # client liveliness tokens remembered (anyone may declare them)

class _HalfOpen:
    """A connection made for an announce, waiting until its client is visible."""

    def __init__(self, query, conn: ZenohConnection, cid: str, public: bytes, until: float):
        self.query, self.conn, self.cid, self.public, self.until = query, conn, cid, public, until


class ZenohListener:
    """Accepts controllers: answers announces on P/accept with one ZenohConnection each.

    `token`: the plant's token; when set, only announces that prove it (or one of `also`,
    e.g. the secret of the controllers `run` starts) are answered, and each connection's keys
    are bound to the token proved. Without it, untagged announces are answered too (with keys
    bound to nothing: whoever answers first is who a tokenless client talks to)."""

    def __init__(self, endpoint: Endpoint, *, max_frame: int = DEFAULT_MAX_FRAME,
                 zenoh_config: str | Path | None = None, zenoh_prefix: str | None = None,
                 token: bytes | None = None, also: tuple = ()):
        z = zenoh_api()
        self._max_frame = max_frame
        self._open_to_all = token is None
        self._tokens = tuple(t for t in (token, *also) if t)
        zenoh_config = zenoh_config or os.environ.get(CONFIG_ENV) or None
        pick = endpoint.port == 0
        attempts = 5 if pick else 1
        for attempt in range(attempts):
            port = free_port(endpoint.host) if pick else endpoint.port
            users = users_file(self._tokens) if token is not None and zenoh_config is None else None
            conf = make_config(listen=[locator(endpoint.host, port)], config_file=zenoh_config,
                               users=users and users[1])
            # What the session will listen on and link out to (routers, other peers, scouting):
            # checked before it opens, in every form Zenoh's config accepts.
            self.locators, self.connects = link_targets(conf, zenoh_config)
            try:
                self._s = ZenohSession(conf, f"cannot listen on {Endpoint('zenoh', endpoint.host, port)}")
                break
            except ConnectError:
                if attempt == attempts - 1:
                    raise
            finally:
                if users is not None:  # zenoh read it when the session opened
                    users[0].cleanup()
        self.endpoint = Endpoint("zenoh", endpoint.host, port)
        self.address = str(self.endpoint)
        self.prefix = zenoh_prefix or f"pantocosim/{port}"
        self._cond = threading.Condition()
        self._pending: deque = deque()
        self._half: OrderedDict[str, _HalfOpen] = OrderedDict()  # used by the accept() thread only
        self._closed = False
        self._conns: dict[str, ZenohConnection] = {}
        self._alive: OrderedDict[str, None] = OrderedDict()
        zs = self._s.z
        # Callbacks run on zenoh's own thread (indirect=False): the default (indirect) starts a
        # non-daemon Python thread per callback, and those kept the interpreter from exiting.
        self._live_sub = zs.liveliness().declare_subscriber(
            f"{self.prefix}/*/alive/client", z.handlers.Callback(self._on_liveliness, indirect=False), history=True)
        self._qbl = zs.declare_queryable(f"{self.prefix}/accept",
                                         z.handlers.Callback(self._on_query, indirect=False))

    @property
    def session(self) -> ZenohSession:
        """The listener's Zenoh session, shared by its connections."""
        return self._s

    def backlog(self) -> tuple[int, int]:
        """(announces queued for accept(), half-made connections): both bounded, whatever
        strangers send."""
        with self._cond:
            return len(self._pending), len(self._half)

    # Both callbacks run on a zenoh thread: they only record and notify, and what they keep
    # is bounded (anyone on the network may declare tokens and send announces).
    def _on_liveliness(self, sample) -> None:
        cid = str(sample.key_expr).split("/")[-3]
        with self._cond:
            if sample.kind == zenoh_api().SampleKind.PUT:
                self._alive[cid] = None
                if len(self._alive) > _ALIVE:
                    self._alive.popitem(last=False)
                self._cond.notify_all()
                return
            self._alive.pop(cid, None)
            conn = self._conns.get(cid)
        if conn is not None:
            conn.peer_gone("peer lost (its zenoh liveliness token disappeared: process ended or link down)")

    def _on_query(self, query) -> None:
        dropped = None
        with self._cond:
            if self._closed:
                dropped = query
            else:
                self._pending.append(query)
                if len(self._pending) > _PENDING:
                    dropped = self._pending.popleft()
                self._cond.notify_all()
        if dropped is not None:
            dropped.drop()

    def accept(self, timeout: float) -> ZenohConnection:
        """The next connection whose client is visible. Never waits on one announce: each
        becomes a half-made connection at once, and all of them are watched together."""
        deadline = time.monotonic() + timeout
        try:
            while True:
                with self._cond:
                    if self._closed:
                        raise PeerClosed("listener closed", peer=self.address)
                    queries = list(self._pending)
                    self._pending.clear()
                for q in queries:
                    self._start(q)
                conn = self._ready(time.monotonic())
                if conn is not None:
                    return conn
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise PeerTimeout(f"no connection within {timeout:g} s", peer=self.address)
                with self._cond:  # the matching status has no callback here: look again in 2 ms
                    self._cond.wait_for(lambda: self._pending or self._closed,
                                        min(remaining, 0.002) if self._half else remaining)
        except PeerClosed:
            self._drop_half()
            raise

    def _start(self, query) -> None:
        """Answer an announce with an error at once, or make its connection (half-made)."""
        try:
            try:
                hello = msgpack.unpackb(query.payload.to_bytes() if query.payload is not None else b"\xc0")
                cid, zid, client_x = hello["cid"], str(hello.get("zid", "?")), hello.get("x")
                if not (isinstance(cid, str) and 8 <= len(cid) <= 64 and cid.isalnum()):
                    raise ValueError(cid)
            except Exception:
                reply_err(query, "malformed announce: expected a msgpack map with a 'cid'")
                return query.drop()
            if hello.get("v") != ANNOUNCE_VERSION or not (isinstance(client_x, bytes) and len(client_x) == 32):
                reply_err(query, f"announce version {hello.get('v')!r} without a 32-byte 'x': this plant speaks "
                                  f"version {ANNOUNCE_VERSION} (token-bound sealed connections, SPEC §2.3); "
                                  "update the client")
                return query.drop()
            tag = hello.get("t")
            token = token_of_announce(self._tokens, tag, self.prefix, cid, client_x)
            if token is None and not (self._open_to_all and tag is None):
                reply_err(query, "this plant has a token and the announce does not prove it: set "
                                  "PANTOCOSIM_TOKEN (or PANTOCOSIM_TOKEN_FILE) to the plant's token" if tag is None else
                                  "the announce proves a token this plant does not have: check PANTOCOSIM_TOKEN"
                                  if self._tokens else
                                  "this plant has no token, and over Zenoh a client with a token only talks to a "
                                  "plant that proves the same one: unset PANTOCOSIM_TOKEN here, or give the plant it")
                return query.drop()
            with self._cond:
                known = self._conns.get(cid)
            half = self._half.get(cid)
            if known is not None or half is not None:  # a repeated announce (a lost reply)
                same = (known or half.conn).client_x == client_x
                if not same:
                    reply_err(query, "this connection id is in use")
                elif known is not None:
                    reply_ok(query, self.prefix, cid, self._s.zid, known.server_x, known.confirm)
                else:  # answer the newest copy when ready
                    half.query.drop()
                    half.query = query
                    return None
                return query.drop()
            mine = Ephemeral()

            def forget() -> None:
                with self._cond:
                    self._conns.pop(cid, None)
            try:
                keys = mine.keys(client_x, token, self.prefix, cid, client_x, mine.public)
                conn = ZenohConnection(self._s, in_key=f"{self.prefix}/{cid}/c2s",
                                       out_key=f"{self.prefix}/{cid}/s2c", token_key=f"{self.prefix}/{cid}/alive/plant",
                                       peer=f"zenoh peer {zid[:8]} (conn {cid})", max_frame=self._max_frame,
                                       owns_session=False, on_close=forget)
                conn.use_keys(keys, client_x, mine.public)
            except Exception as e:  # the session is closing under us, or a bad public value
                reply_err(query, f"the plant could not open the connection: {e}")
                return query.drop()
            self._half[cid] = _HalfOpen(query, conn, cid, mine.public, time.monotonic() + _ACCEPT_MATCH_WAIT)
            while len(self._half) > _HALF_OPEN:  # a flood of announces: the oldest goes first
                self._refuse(self._half.popitem(last=False)[1], "too many connections being made at once")
        except Exception:
            query.drop()

    def _ready(self, now: float) -> ZenohConnection | None:
        """A half-made connection whose client's token is alive and subscriber matched;
        expired ones are refused on the way."""
        for cid, h in list(self._half.items()):
            with self._cond:
                alive = cid in self._alive
            # (a zenoh call: never made under our lock, which zenoh's callbacks take)
            ready = alive and h.conn.peer_subscribed()
            if ready:
                with self._cond:
                    self._conns[cid] = h.conn
                del self._half[cid]
                reply_ok(h.query, self.prefix, cid, self._s.zid, h.public, h.conn.confirm)
                h.query.drop()
                return h.conn
            if now >= h.until:
                del self._half[cid]
                self._refuse(h, "the client's subscriber or liveliness token is not visible to the plant")
        return None

    @staticmethod
    def _refuse(h: _HalfOpen, why: str) -> None:
        h.conn.refuse()  # no in-band close sample: the client may announce again
        reply_err(h.query, why)
        try:
            h.query.drop()
        except Exception:
            pass

    def _drop_half(self) -> None:
        while self._half:
            self._refuse(self._half.popitem()[1], "the plant is closing")

    def close(self) -> None:
        with self._cond:
            if self._closed:
                return
            self._closed = True
            pending, self._pending = list(self._pending), deque()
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
