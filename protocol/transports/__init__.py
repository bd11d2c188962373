"""The only code that touches sockets or zenoh. `listen` and `connect` pick the transport
from the endpoint's scheme; every connection has send(bytes), recv(timeout), close(), peer."""
from __future__ import annotations

from ..endpoints import Endpoint, parse_endpoint
from ..errors import ConfigError
from ..framing import DEFAULT_MAX_FRAME

__all__ = ["listen", "connect"]


def listen(endpoint: str | Endpoint, *, max_frame: int = DEFAULT_MAX_FRAME, **options):
    ep = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
    if ep.kind == "tcp":
        from .tcp import TcpListener
        return TcpListener(ep, max_frame=max_frame)
    if ep.kind in ("memory", "inline"):  # inline: the client side connects with inline.connect
        from .memory import MemoryListener
        return MemoryListener(ep)
    if ep.kind == "zenoh":
        from .zenoh.listener import ZenohListener
        return ZenohListener(ep, max_frame=max_frame, **options)
    if ep.kind == "raw+tcp":  # options: raw (the [transport.raw] table or RawSettings), token
        from .raw import RawListener, settings_from
        return RawListener(ep, settings_from(options), token=options.get("token"))
    raise ConfigError(f"no transport for {ep}")


def connect(endpoint: str | Endpoint, timeout: float, *, max_frame: int = DEFAULT_MAX_FRAME, **options):
    ep = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
    if ep.kind == "tcp":
        from .tcp import connect as tcp_connect
        return tcp_connect(ep, timeout, max_frame=max_frame)
    if ep.kind == "memory":
        from .memory import connect as memory_connect
        return memory_connect(ep, timeout)
    if ep.kind == "zenoh":
        from .zenoh.listener import connect as zenoh_connect
        return zenoh_connect(ep, timeout, max_frame=max_frame, **options)
    raise ConfigError(f"no transport for {ep}")
