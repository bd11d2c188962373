"""The only code that touches sockets or zenoh. `listen` and `connect` pick the transport
from the endpoint's scheme; every connection has send(bytes), recv(timeout), close(), peer."""
from __future__ import annotations

from ..endpoints import Endpoint, parse_endpoint
from ..errors import ConfigError
from ..framing import DEFAULT_MAX_FRAME

__all__ = ["listen", "connect"]


def listen(endpoint: str | Endpoint, *, max_frame: int = DEFAULT_MAX_FRAME, token: bytes | None = None,
           also: tuple = (), **options):
    """`token`: the plant's token, `also`: other secrets it admits (run's controllers). Over
    TCP the protocol checks them; raw+tcp and Zenoh use them in the transport too."""
    ep = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
    if ep.kind == "tcp":
        from .tcp import TcpListener
        return TcpListener(ep, max_frame=max_frame)
    if ep.kind in ("memory", "inline"):  # inline: the client side connects with inline.connect
        from .memory import MemoryListener
        return MemoryListener(ep)
    if ep.kind == "zenoh":
        from .zenoh.listener import ZenohListener
        return ZenohListener(ep, max_frame=max_frame, token=token, also=also, **options)
    if ep.kind == "raw+tcp":  # options: raw (the [transport.raw] table or RawSettings), token
        from .raw import RawListener, settings_from
        return RawListener(ep, settings_from(options), token=token)
    raise ConfigError(f"no transport for {ep}")


def connect(endpoint: str | Endpoint, timeout: float, *, max_frame: int = DEFAULT_MAX_FRAME,
            token: bytes | None = None, **options):
    """`token`: the client's token; Zenoh binds the connection's keys to it (SPEC §2.3)."""
    ep = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
    if ep.kind == "tcp":
        from .tcp import connect as tcp_connect
        return tcp_connect(ep, timeout, max_frame=max_frame)
    if ep.kind == "memory":
        from .memory import connect as memory_connect
        return memory_connect(ep, timeout)
    if ep.kind == "zenoh":
        from .zenoh.client import connect as zenoh_connect
        return zenoh_connect(ep, timeout, max_frame=max_frame, token=token, **options)
    raise ConfigError(f"no transport for {ep}")
