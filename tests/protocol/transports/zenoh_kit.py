"""Shared pieces of the Zenoh transport tests: a connected pair of endpoints, the sockets this
process holds (to see what listens where), and the Zenoh config of a test's own sessions and
files (a bare session, a router process, the JSON5 base of a loopback peer)."""
from __future__ import annotations

import inspect
import os
import socket
import threading
from pathlib import Path

from protocol.transports import connect, listen


# The start of a JSON5 config file for a peer that finds nobody by itself.
BASE = 'mode: "peer", scouting: { multicast: { enabled: false }, gossip: { enabled: false } }'


def open_session(mode: str = "peer", listen=(), connect=()):
    """A bare Zenoh session, no scouting: what anyone who reaches a port can open."""
    import json

    import zenoh
    c = zenoh.Config()
    for key, value in (("mode", mode), ("scouting/multicast/enabled", False), ("scouting/gossip/enabled", False),
                       ("listen/endpoints", list(listen)), ("connect/endpoints", list(connect))):
        c.insert_json5(key, json.dumps(value))
    return zenoh.open(c)


# The same function for the scripts tests start as processes (`python -c OPEN_SESSION + ...`).
OPEN_SESSION = inspect.getsource(open_session) + "\n"

# A router on 127.0.0.1:argv[1] (standing in for zenohd) until its stdin closes.
ROUTER = OPEN_SESSION + """
import sys
with open_session("router", listen=[f"tcp/127.0.0.1:{sys.argv[1]}"]):
    print("router up", flush=True)
    sys.stdin.read()  # until the test closes our stdin
"""


def pair(**options):
    lst = listen("zenoh://127.0.0.1:0", **options.get("listen", {}))
    box: dict = {}
    t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
    t.start()
    try:
        c = connect(lst.address, 10.0, **options.get("connect", {}))
    finally:
        t.join(10.0)
    return lst, box["s"], c


def my_sockets() -> dict[str, list[tuple[str, str]]]:
    """{proto: [(local address, state), ...]} of the sockets this process holds (Linux /proc)."""
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out: dict[str, list] = {}
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{proto}").read_text().splitlines()[1:]:
            f = line.split()
            if f[9] in inodes:
                out.setdefault(proto, []).append((_addr(f[1], proto.endswith("6")), f[3]))
    return out


def _addr(hexaddr: str, v6: bool) -> str:
    host, port = hexaddr.split(":")
    raw = bytes.fromhex(host)
    if v6:
        raw = b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
        return f"[{socket.inet_ntop(socket.AF_INET6, raw)}]:{int(port, 16)}"
    return f"{socket.inet_ntop(socket.AF_INET, raw[::-1])}:{int(port, 16)}"


LISTEN = "0A"

