"""The observer's session behind `plant-server watch`: connect, say HELLO as an observer
(watch), and fold every copy the plant sends (STATE, CONTROL, NOTICE, BYE) into a LiveView
until the run ends. The text view (plant_server/commands/watch.py) and the window (plot.py) are fed from here.
"""
from __future__ import annotations

import time
from typing import Callable

from protocol import errors as E
from protocol.handshake import client_handshake
from protocol.messages import Bye, Control, Notice, State
from protocol.transports import connect

from plant_server.watch.view import LiveView


def watch(endpoint: str, *, signal: str = "contact_force", name: str = "watch", token: bytes | None = None,
          timeout: float = 3600.0, on_message: Callable[[LiveView, float], None] = lambda view, now: None,
          zenoh_config: str | None = None) -> LiveView:
    """Observe the run at `endpoint` until it ends; `on_message(view, now)` after each message.
    Returns the view; `view.ended` says how it ended ("finished", or the error)."""
    options = {"zenoh_config": zenoh_config} if zenoh_config and endpoint.startswith("zenoh://") else {}
    conn = connect(endpoint, min(timeout, 10.0), token=token, **options)
    ch, welcome = client_handshake(conn, name=name, role="observer", token=token, timeout=min(timeout, 10.0),
                                   watch=True)
    view = LiveView(welcome, signal)
    try:
        while view.ended is None:
            m = ch.recv(timeout)
            now = time.monotonic()
            if isinstance(m, State):
                view.state(m.k, m.y, now)
            elif isinstance(m, Control):
                view.control(m.k, m.u)
            elif isinstance(m, Notice):
                view.notice(m.dropped, m.active)
            elif isinstance(m, Bye):
                view.end(m.reason)
            on_message(view, now)
    except E.PantocosimError as e:
        view.end(f"lost: {e}")
    finally:
        ch.close()
    return view
