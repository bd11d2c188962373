"""The controller's side of a Zenoh connection's handshake: open a session to the plant,
announce until a reply that proves the keys comes, and return once both ends can hear each
other. Part of the zenoh transport (the package docstring describes the protocol)."""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from protocol.endpoints import Endpoint
from protocol.errors import ConnectError
from protocol.framing import DEFAULT_MAX_FRAME
from protocol.transports.zenoh.announce import announce, confirmed
from protocol.transports.zenoh.config import CONFIG_ENV, ZENOH_LOGIN_ENV, locator, make_config, zenoh_api
from protocol.transports.zenoh.keys import Ephemeral, zenoh_login
from protocol.transports.zenoh.link import ZenohConnection
from protocol.transports.zenoh.session import ZenohSession

_CONNECT_RETRY = (0.005, 0.2)  # s between two announces that nobody answered: first, at most


def connect(endpoint: Endpoint, timeout: float, *, max_frame: int = DEFAULT_MAX_FRAME,
            zenoh_config: str | Path | None = None, zenoh_prefix: str | None = None,
            token: bytes | None = None) -> ZenohConnection:
    """Open a session to the plant and announce ourselves until it answers (the plant may
    still be starting), all within `timeout`. With a `token`, only a reply that proves the same
    token is taken (a party in the middle without it is ignored), and the keys are bound to it."""
    z = zenoh_api()
    deadline = time.monotonic() + timeout
    zenoh_config = zenoh_config or os.environ.get(CONFIG_ENV) or None
    prefix = zenoh_prefix or f"pantocosim/{endpoint.port}"
    login = bool(token) and zenoh_config is None and os.environ.get(ZENOH_LOGIN_ENV, "1") != "0"
    conf = make_config(connect=[locator(endpoint.host, endpoint.port)], config_file=zenoh_config,
                       login=zenoh_login(token) if login else None)
    session = ZenohSession(conf, f"cannot connect to {endpoint}")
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
                conn.peer_gone("plant lost (its zenoh liveliness token disappeared: process ended, "
                               "link down or connection closed)")
            else:  # the plant dropped a half-made connection: announce again
                seen.clear()
        conn.watch_peer_token(f"{prefix}/{cid}/alive/plant", on_plant_token)
        mine = Ephemeral()
        keys, answer = _announce_until_answered(session, endpoint, prefix, cid, mine, token, deadline,
                                                timeout, zenoh_config=zenoh_config, login=login)
        conn.use_keys(keys, mine.public, answer["x"])
        if not (_wait_subscribed(conn, deadline) and seen.wait(max(0.0, deadline - time.monotonic()))):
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


def _announce_until_answered(session: ZenohSession, endpoint: Endpoint, prefix: str, cid: str,
                             mine: Ephemeral, token: bytes | None, deadline: float, timeout: float, *,
                             zenoh_config, login: bool):
    """(keys, reply) of the first reply that confirms the keys; repeats the announce (the
    plant may still be starting) and raises ConnectError, saying what was seen, at the deadline."""
    z = zenoh_api()
    hello = announce(prefix, cid, session.zid, mine.public, token)
    why = "no pantocosim plant answered"
    retry = _CONNECT_RETRY[0]
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise _no_answer(session, endpoint, prefix, timeout, why, zenoh_config=zenoh_config, login=login)
        for reply in session.z.get(f"{prefix}/accept", payload=hello, timeout=min(remaining, 2.0),
                                   consolidation=z.ConsolidationMode.NONE):
            if reply.ok is not None:
                answer, doubt = confirmed(reply.ok, mine, token, prefix, cid)
                if answer is not None:
                    return answer
                why = doubt  # someone else answered (or a broken plant): wait for one that proves it
            elif reply.err is not None and reply.err.payload is not None:
                why = f"the plant refused: {reply.err.payload.to_bytes().decode(errors='replace')}"
        time.sleep(min(retry, max(0.0, deadline - time.monotonic())))
        retry = min(_CONNECT_RETRY[1], retry * 1.5)


def _no_answer(session: ZenohSession, endpoint: Endpoint, prefix: str, timeout: float, why: str, *,
               zenoh_config, login: bool) -> ConnectError:
    """What went wrong when no reply was taken: no link at all, or a link and no plant behind it."""
    z_info = session.z.info
    if not (z_info.peers_zid() or z_info.routers_zid()):
        hint = "" if zenoh_config else (
            "; a plant without a token refuses the Zenoh login a client with one presents: unset "
            f"PANTOCOSIM_TOKEN (or set {ZENOH_LOGIN_ENV}=0)" if login else
            "; a plant with a token refuses Zenoh sessions without it: set PANTOCOSIM_TOKEN")
        return ConnectError(f"cannot connect to {endpoint} within {timeout:g} s: no zenoh link came up "
                            "(nothing listens there: no plant server runs at that endpoint, or its run "
                            "has finished; or it refused this session: check the zenoh config, "
                            f"user/password, TLS){hint}")
    return ConnectError(f"cannot connect to {endpoint} within {timeout:g} s: the zenoh link is up but "
                        f"{why} on {prefix}/accept: no plant server runs behind that link, or its run has "
                        "finished; check the endpoint and the port")


def _wait_subscribed(conn: ZenohConnection, end: float) -> bool:
    while True:
        if conn.peer_subscribed():
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.001)
