"""Security by default: loopback unless told otherwise, and a token to listen elsewhere."""
from __future__ import annotations

import ipaddress

from protocol.endpoints import IN_PROCESS, Endpoint
from protocol.errors import ConfigError
from protocol.transports.base import Listener, LinksOut


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


def check_bind(endpoint: Endpoint, token: bytes | None) -> None:
    if endpoint.kind in IN_PROCESS or is_loopback(endpoint.host) or token is not None:
        return
    raise ConfigError(
        f"refusing to listen on {endpoint} without a token: anyone who can reach it could drive "
        "the plant. Set PANTOCOSIM_TOKEN=<secret> (or PANTOCOSIM_TOKEN_FILE=<file>) here and on "
        "every controller, or listen on 127.0.0.1")


def check_raw_bind(endpoint: Endpoint, allow) -> None:
    """A raw peer (raw+tcp://, Simulink's blocks) cannot prove anything: listening beyond
    loopback needs the addresses that may connect, in transport.raw.allow."""
    if is_loopback(endpoint.host) or allow:
        return
    raise ConfigError(
        f"refusing to listen on {endpoint} for raw doubles without transport.raw.allow: a raw peer has "
        "no credentials, so list the addresses that may connect (allow = [\"10.0.0.7\"]), or listen on "
        "127.0.0.1")


def check_where(endpoint: Endpoint, token: bytes | None, raw_allow=()) -> None:
    """May a plant listen on `endpoint`? A raw peer by transport.raw.allow, any other by the
    token (check_raw_bind, check_bind). PlantRun asks before it listens; a scenario run asks
    first, before it builds the plant (an FE model takes seconds to refuse for nothing)."""
    if endpoint.kind == "raw+tcp":
        check_raw_bind(endpoint, raw_allow)
    else:
        check_bind(endpoint, token)


def check_listening(listener: Listener, token: bytes | None) -> None:
    """What the listener really listens on (its locators: a Zenoh config file may add
    endpoints the endpoint string does not show), and what it connects to (a Zenoh session's
    connect endpoints: a router elsewhere lets everyone who reaches the router in), must be
    loopback too, unless there is a token."""
    if token is not None:
        return
    links = [("listen on", loc) for loc in listener.locators] + \
            [("connect to", loc) for loc in (listener.connects if isinstance(listener, LinksOut) else ())]
    for verb, loc in links:
        proto, _, rest = loc.partition("/")
        host = rest.split("?")[0].split("#")[0].rsplit(":", 1)[0].strip("[]") if rest else ""
        if host and not is_loopback(host):
            listener.close()
            raise ConfigError(
                f"refusing to {verb} {loc} (from the Zenoh configuration) without a token: whoever reaches "
                f"it could drive the plant. Set PANTOCOSIM_TOKEN=<secret> (or PANTOCOSIM_TOKEN_FILE=<file>) "
                "here and on every controller, or keep to 127.0.0.1")
