"""Zenoh transport (eclipse-zenoh 1.x): whole payloads as Zenoh samples, no framing.

Embedded by default: the plant's listener opens a Zenoh session in peer mode that listens
on tcp/HOST:PORT only (multicast and gossip scouting off); each controller opens its own
peer session that connects there and listens nowhere. A Zenoh JSON5 file
(`zenoh_config=PATH`, else $PANTOCOSIM_ZENOH_CONFIG) replaces those defaults for routers, other hosts, TLS or
user/password. docs/zenoh.md has the design, the measurements behind it and the pitfalls.

Key expressions, all under one prefix P = pantocosim/<PORT> (PORT from the endpoint;
`zenoh_prefix=` overrides it; Zenoh's own `namespace` setting isolates whole networks):

    P/accept                 queryable of the listener: a client's announce {v, cid, zid, x, t}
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
to drop single samples of 40 KiB and more. Every sample of a connection is sealed (AES-GCM)
with keys the announce and its reply agree (X25519 + HKDF bound to the token, keys.py): a
session that did not make the connection can neither read it nor speak in it, and a client
with a token takes only a reply that proves the token (SPEC §2.3). The listener never waits
on one announce (half-made connections are watched together) and bounds what strangers can
make it keep.

The code, by idea: config.py builds the config (defaults, file, runtime settings),
session.py holds a session and its watchdog, keys.py the connection key and the seal,
link.py one connection (pieces, deadlines, liveliness); this file the handshake
(ZenohListener, connect).
"""
from __future__ import annotations

import hmac
import os
import threading
import time
from collections import OrderedDict, deque
from pathlib import Path

import msgpack

from protocol.endpoints import Endpoint
from protocol.errors import ConnectError, PeerClosed, PeerTimeout
from protocol.framing import DEFAULT_MAX_FRAME
# Re-exported: tests and bench/ reach these through this module.
from protocol.transports.zenoh.config import (CONFIG_ENV, ZENOH_LOGIN_ENV, _free_port, _locator, _z,
                                              link_targets, make_config)
from protocol.transports.zenoh.keys import Ephemeral, announce_tag, token_of_announce, zenoh_login
from protocol.transports.zenoh.link import ZenohConnection
from protocol.transports.zenoh.session import _Session

ANNOUNCE_VERSION = 3  # 3: keys bound to the token (HKDF), the reply confirms them, samples AES-GCM sealed
_ACCEPT_MATCH_WAIT = 2.0   # s a half-made connection may wait for its client's subscriber and token
_HALF_OPEN = 64            # half-made connections at once; a new announce beyond that drops the oldest
_PENDING = 256             # announces queued for accept(); beyond that the oldest is dropped
_ALIVE = 65536             # client liveliness tokens remembered (anyone may declare them)
_CONNECT_RETRY = (0.005, 0.2)  # s between two announces that nobody answered: first, at most


# --- server side ---------------------------------------------------------------------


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
        z = _z()
        self._max_frame = max_frame
        self._open_to_all = token is None
        self._tokens = tuple(t for t in (token, *also) if t)
        zenoh_config = zenoh_config or os.environ.get(CONFIG_ENV) or None
        pick = endpoint.port == 0
        attempts = 5 if pick else 1
        for attempt in range(attempts):
            port = _free_port(endpoint.host) if pick else endpoint.port
            users = _users_file(self._tokens) if token is not None and zenoh_config is None else None
            conf = make_config(listen=[_locator(endpoint.host, port)], config_file=zenoh_config,
                               users=users and users[1])
            # What the session will listen on and link out to (routers, other peers, scouting):
            # checked before it opens, in every form Zenoh's config accepts.
            self.locators, self.connects = link_targets(conf, zenoh_config)
            try:
                self._s = _Session(conf, f"cannot listen on {Endpoint('zenoh', endpoint.host, port)}")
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

    # Both callbacks run on a zenoh thread: they only record and notify, and what they keep
    # is bounded (anyone on the network may declare tokens and send announces).
    def _on_liveliness(self, sample) -> None:
        cid = str(sample.key_expr).split("/")[-3]
        with self._cond:
            if sample.kind == _z().SampleKind.PUT:
                self._alive[cid] = None
                if len(self._alive) > _ALIVE:
                    self._alive.popitem(last=False)
                self._cond.notify_all()
                return
            self._alive.pop(cid, None)
            conn = self._conns.get(cid)
        if conn is not None:
            conn._peer_gone("peer lost (its zenoh liveliness token disappeared: process ended or link down)")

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
                _reply_err(query, "malformed announce: expected a msgpack map with a 'cid'")
                return query.drop()
            if hello.get("v") != ANNOUNCE_VERSION or not (isinstance(client_x, bytes) and len(client_x) == 32):
                _reply_err(query, f"announce version {hello.get('v')!r} without a 32-byte 'x': this plant speaks "
                                  f"version {ANNOUNCE_VERSION} (token-bound sealed connections, SPEC §2.3); "
                                  "update the client")
                return query.drop()
            tag = hello.get("t")
            token = token_of_announce(self._tokens, tag, self.prefix, cid, client_x)
            if token is None and not (self._open_to_all and tag is None):
                _reply_err(query, "this plant has a token and the announce does not prove it: set "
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
                same = (known or half.conn)._client_x == client_x
                if not same:
                    _reply_err(query, "this connection id is in use")
                elif known is not None:
                    _reply(query, self.prefix, cid, self._s.zid, known._server_x, known._confirm)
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
                conn.use_keys(keys)
                conn._client_x, conn._server_x, conn._confirm = client_x, mine.public, keys.confirm
            except Exception as e:  # the session is closing under us, or a bad public value
                _reply_err(query, f"the plant could not open the connection: {e}")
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
            ready = alive and h.conn._pub.matching_status.matching
            if ready:
                with self._cond:
                    self._conns[cid] = h.conn
                del self._half[cid]
                _reply(h.query, self.prefix, cid, self._s.zid, h.public, h.conn._confirm)
                h.query.drop()
                return h.conn
            if now >= h.until:
                del self._half[cid]
                self._refuse(h, "the client's subscriber or liveliness token is not visible to the plant")
        return None

    @staticmethod
    def _refuse(h: _HalfOpen, why: str) -> None:
        h.conn._gone = "refused"  # closes without the in-band close sample: the client
        h.conn.close()            # may announce again, and its s2c must stay clean
        _reply_err(h.query, why)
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



def _users_file(tokens) -> tuple:
    """(its private directory, path): Zenoh's user/password dictionary of the logins the
    tokens give (keys.zenoh_login), readable by us only; removed once the session is open."""
    import tempfile
    folder = tempfile.TemporaryDirectory(prefix="pantocosim-zenoh-")  # mode 0700
    path = Path(folder.name) / "users.txt"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.writelines(f"{user}:{password}\n" for user, password in map(zenoh_login, tokens))
    return folder, path


def _reply(query, prefix: str, cid: str, zid: str, server_x: bytes, confirm: bytes) -> None:
    try:
        query.reply(f"{prefix}/accept", msgpack.packb({"v": ANNOUNCE_VERSION, "cid": cid, "zid": zid,
                                                       "x": server_x, "ok": confirm}))
    except Exception:
        pass  # the client gave up on this announce; it repeats it


def _reply_err(query, why: str) -> None:
    try:
        query.reply_err(why.encode())
    except Exception:
        pass


def _confirmed(sample, mine: Ephemeral, token: bytes | None, prefix: str, cid: str):
    """((keys, reply), None) for a reply whose confirmation proves it knows the keys (so, with a
    token, that it knows the token); (None, why not) otherwise."""
    try:
        answer = msgpack.unpackb(sample.payload.to_bytes())
        server_x = answer["x"]
        keys = mine.keys(server_x, token, prefix, cid, mine.public, server_x)
    except Exception:
        return None, "a reply on the accept key was not a pantocosim plant's (announce version " \
                     f"{ANNOUNCE_VERSION})"
    if answer.get("cid") != cid or not (isinstance(answer.get("ok"), bytes)
                                        and hmac.compare_digest(answer["ok"], keys.confirm)):
        return None, ("a reply did not prove the token (another session answered the announce, or the plant "
                      "has another token)" if token else "a reply did not confirm the keys")
    return (keys, answer), None


def _wait_matched(pub, end: float) -> bool:
    while True:
        if pub.matching_status.matching:
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.001)


# --- client side ---------------------------------------------------------------------


def connect(endpoint: Endpoint, timeout: float, *, max_frame: int = DEFAULT_MAX_FRAME,
            zenoh_config: str | Path | None = None, zenoh_prefix: str | None = None,
            token: bytes | None = None) -> ZenohConnection:
    """Open a session to the plant and announce ourselves until it answers (the plant may
    still be starting), all within `timeout`. With a `token`, only a reply that proves the same
    token is taken (a party in the middle without it is ignored), and the keys are bound to it."""
    z = _z()
    deadline = time.monotonic() + timeout
    zenoh_config = zenoh_config or os.environ.get(CONFIG_ENV) or None
    prefix = zenoh_prefix or f"pantocosim/{endpoint.port}"
    login = token and zenoh_config is None and os.environ.get(ZENOH_LOGIN_ENV, "1") != "0"
    conf = make_config(connect=[_locator(endpoint.host, endpoint.port)], config_file=zenoh_config,
                       login=zenoh_login(token) if login else None)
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
        hello = {"v": ANNOUNCE_VERSION, "cid": cid, "zid": session.zid, "x": mine.public}
        if token:
            hello["t"] = announce_tag(token, prefix, cid, mine.public)
        announce = msgpack.packb(hello)
        why = "no pantocosim plant answered"
        retry = _CONNECT_RETRY[0]
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                z_info = session.z.info
                if not (z_info.peers_zid() or z_info.routers_zid()):
                    hint = "" if zenoh_config else (
                        "; a plant without a token refuses the Zenoh login a client with one presents: unset "
                        f"PANTOCOSIM_TOKEN (or set {ZENOH_LOGIN_ENV}=0)" if login else
                        "; a plant with a token refuses Zenoh sessions without it: set PANTOCOSIM_TOKEN")
                    raise ConnectError(f"cannot connect to {endpoint} within {timeout:g} s: no zenoh link came up "
                                       "(nothing listens there: no plant server runs at that endpoint, or its run "
                                       "has finished; or it refused this session: check the zenoh config, "
                                       f"user/password, TLS){hint}")
                raise ConnectError(f"cannot connect to {endpoint} within {timeout:g} s: the zenoh link is up but "
                                   f"{why} on {prefix}/accept: no plant server runs behind that link, or its run has "
                                   "finished; check the endpoint and the port")
            answer = None
            for reply in session.z.get(f"{prefix}/accept", payload=announce, timeout=min(remaining, 2.0),
                                       consolidation=z.ConsolidationMode.NONE):
                if reply.ok is not None:
                    keys, doubt = _confirmed(reply.ok, mine, token, prefix, cid)
                    if keys is not None:
                        answer = keys
                        break
                    why = doubt  # someone else answered (or a broken plant): wait for one that proves it
                elif reply.err is not None and reply.err.payload is not None:
                    why = f"the plant refused: {reply.err.payload.to_bytes().decode(errors='replace')}"
            if answer is not None:
                keys, answer = answer
                conn.use_keys(keys)
                conn._client_x, conn._server_x = mine.public, answer["x"]
                break
            time.sleep(min(retry, max(0.0, deadline - time.monotonic())))
            retry = min(_CONNECT_RETRY[1], retry * 1.5)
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
