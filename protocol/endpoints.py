"""Endpoint strings: tcp://HOST:PORT, zenoh://HOST:PORT, raw+tcp://HOST:PORT (raw doubles, for
Simulink's TCP/IP blocks), memory://NAME, inline://NAME (both in this process). Pure parsing."""
from __future__ import annotations

from dataclasses import dataclass

from .errors import ConfigError

KINDS = ("tcp", "zenoh", "memory", "raw+tcp", "inline")
IN_PROCESS = ("memory", "inline")


@dataclass(frozen=True)
class Endpoint:
    kind: str
    host: str = ""
    port: int = 0
    name: str = ""

    def __str__(self) -> str:
        if self.kind in IN_PROCESS:
            return f"{self.kind}://{self.name}"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.kind}://{host}:{self.port}"


def parse_endpoint(text: str) -> Endpoint:
    kind, sep, rest = text.partition("://")
    if not sep or kind not in KINDS:
        raise ConfigError(f"endpoint {text!r}: expected tcp://HOST:PORT, zenoh://HOST:PORT, raw+tcp://HOST:PORT "
                          "memory://NAME or inline://NAME")
    if kind in IN_PROCESS:
        if not rest:
            raise ConfigError(f"endpoint {text!r}: {kind} endpoints need a name, e.g. {kind}://run1")
        return Endpoint(kind, name=rest)
    if rest.startswith("["):
        host, _, port = rest[1:].partition("]:")
    else:
        host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConfigError(f"endpoint {text!r}: expected {kind}://HOST:PORT with PORT 0-65535 "
                          f"(0 picks a free port), e.g. {kind}://127.0.0.1:7447")
    return Endpoint(kind, host, int(port))
