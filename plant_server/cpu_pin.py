"""Which CPU a local run pins its plant and controllers to (`--pin auto|none|N`,
`transport.pin`). A lockstep round trip between two processes is far cheaper on one CPU than
across two (docs/benchmarks.md); `auto` takes the CPU that was least busy over a short look
at /proc/stat, so that runs started side by side do not all pile onto the same one (the
choice used to be always the last CPU)."""
from __future__ import annotations

import os
import time

from protocol.errors import ConfigError

SAMPLE_S = 0.1  # how long `auto` watches the CPUs


def parse_pin(value) -> str | int:
    """"auto", "none" or a CPU number, from a flag or a scenario value (true = auto, false = none)."""
    if value is True or value == "auto":
        return "auto"
    if value is False or value == "none":
        return "none"
    if (isinstance(value, int) and value >= 0) or (isinstance(value, str) and value.isdigit()):
        return int(value)  # (booleans were taken above)
    raise ConfigError(f"pin {value!r}: expected auto, none or a CPU number (e.g. 0)")


def pick_cpu(allowed, busy: dict[int, float]) -> int:
    """The allowed CPU with the smallest busy fraction; ties go to the highest number."""
    return min(sorted(allowed, reverse=True), key=lambda c: busy.get(c, 0.0))


def cpu_times() -> dict[int, tuple[int, int]]:
    """(busy, total) jiffies per CPU from /proc/stat; {} where there is none."""
    out = {}
    try:
        with open("/proc/stat") as f:
            for line in f:
                name, *fields = line.split()
                if name.startswith("cpu") and name[3:].isdigit():
                    ticks = [int(x) for x in fields[:8]]
                    idle = ticks[3] + ticks[4]  # idle + iowait
                    out[int(name[3:])] = (sum(ticks) - idle, sum(ticks))
    except OSError:
        pass
    return out


def busy_fractions(sample_s: float = SAMPLE_S) -> dict[int, float]:
    a = cpu_times()
    time.sleep(sample_s)
    b = cpu_times()
    return {c: (b[c][0] - a[c][0]) / max(1, b[c][1] - a[c][1]) for c in a if c in b}


def pin(choice: str | int = "auto") -> int | None:
    """Pin this process (and what it starts from now on) to one CPU; returns it (None: not pinned)."""
    try:
        allowed = os.sched_getaffinity(0)
    except (AttributeError, OSError):
        return None
    if choice == "none":
        return None
    if choice == "auto":
        cpu = pick_cpu(allowed, busy_fractions() if len(allowed) > 1 else {})
    else:
        if choice not in allowed:
            raise ConfigError(f"pin {choice}: CPU {choice} is not one this process may use "
                              f"({', '.join(map(str, sorted(allowed)))}); use one of them, auto or none")
        cpu = choice
    os.sched_setaffinity(0, {cpu})
    return cpu
