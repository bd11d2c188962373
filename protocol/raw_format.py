"""The raw-doubles wire of Simulink's TCP/IP blocks: per sample a fixed count of one numeric
type, no header, no length, no step index. Pure packing and the settings that define it.

A frame of the plant is the n_y measurements in WELCOME's order (= the trace's columns
between `t` and the first `u_`); a frame of the controller is the n_u controls in WELCOME's
order (= the trace's `u_` columns).
"""
from __future__ import annotations

import ipaddress
import math
import struct
import sys
from dataclasses import dataclass

from .errors import ConfigError, NonFiniteValue

BYTE_ORDERS = {"big": ">", "little": "<"}
DTYPES = {"f64": ("d", 8), "f32": ("f", 4)}
FIRST = ("plant", "controller")


@dataclass(frozen=True)
class RawSettings:
    """[transport.raw]: byte_order, dtype, connections (1: one socket both ways; 2: a socket
    for the measurements on PORT and one for the controls on PORT + 1), first (who sends
    first each sample), initial_control (applied at step 0 when the controller sends first),
    allow (peer addresses beyond loopback), name (the controller's name in the results)."""
    byte_order: str = "big"
    dtype: str = "f64"
    connections: int = 1
    first: str = "plant"
    initial_control: tuple[float, ...] | None = None
    allow: tuple[str, ...] = ()
    name: str = "simulink"

    def __post_init__(self):
        problems = []
        if self.byte_order not in BYTE_ORDERS:
            problems.append(f"byte_order {self.byte_order!r}: use one of {', '.join(BYTE_ORDERS)}")
        if self.dtype not in DTYPES:
            problems.append(f"dtype {self.dtype!r}: use one of {', '.join(DTYPES)}")
        if self.connections not in (1, 2):
            problems.append(f"connections {self.connections!r}: 1 (one socket) or 2 (a Send and a Receive block)")
        if self.first not in FIRST:
            problems.append(f"first {self.first!r}: use one of {', '.join(FIRST)}")
        if self.initial_control is not None and not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in self.initial_control):
            problems.append(f"initial_control {list(self.initial_control)!r}: finite numbers, one per control")
        for entry in self.allow:
            try:
                ipaddress.ip_network(entry, strict=False)
            except (TypeError, ValueError):
                problems.append(f"allow: {entry!r} is not an IP address or network (e.g. \"10.0.0.7\", \"10.0.0.0/24\")")
        if not isinstance(self.name, str) or not self.name:
            problems.append(f"name {self.name!r}: a non-empty string")
        if problems:
            raise ConfigError("transport.raw: " + "; ".join(problems))

    @classmethod
    def from_table(cls, table: dict | None) -> "RawSettings":
        t = dict(table or {})
        unknown = set(t) - {"byte_order", "dtype", "connections", "first", "initial_control", "allow", "name"}
        if unknown:
            raise ConfigError(f"transport.raw: unknown key(s) {', '.join(sorted(unknown))}")
        if "initial_control" in t:
            t["initial_control"] = tuple(t["initial_control"])
        if "allow" in t:
            t["allow"] = tuple(t["allow"])
        return cls(**t)


CHECKED_STEPS = 10       # the first frames of controls checked for plausibility (a wrong byte order shows at once)
IMPLAUSIBLE_FACTOR = 1e6  # beyond this many times the control's largest limit, no controller meant it
IMPLAUSIBLE_UNLIMITED = 1e12  # the same bound for a control without finite limits


def implausible(u, limits) -> str | None:
    """Why the controls `u` cannot be what a controller meant, or None. `limits`: (lo, hi) per
    control. Byte-swapped doubles of ordinary values are subnormal (120.0 -> 1.2e-319) or huge;
    0.0 is the same either way and is fine."""
    for i, (v, (lo, hi)) in enumerate(zip(u, limits)):
        if v != 0.0 and abs(v) < sys.float_info.min:
            return f"control {i} is {v!r}, a subnormal number"
        bounds = [abs(x) for x in (lo, hi) if x is not None and math.isfinite(x)]
        bound = IMPLAUSIBLE_FACTOR * max([1.0, *bounds]) if bounds else IMPLAUSIBLE_UNLIMITED
        if abs(v) > bound:
            return f"control {i} is {v!r}, beyond any plausible value (its limits are {lo!r} .. {hi!r})"
    return None


class RawFormat:
    """Packing for one run: n_y measurements out, n_u controls in."""

    def __init__(self, settings: RawSettings, n_y: int, n_u: int):
        code, self.size = DTYPES[settings.dtype]
        order = BYTE_ORDERS[settings.byte_order]
        self.n_y, self.n_u = n_y, n_u
        self._y = struct.Struct(f"{order}{n_y}{code}")
        self._u = struct.Struct(f"{order}{n_u}{code}")
        self.y_bytes, self.u_bytes = self._y.size, self._u.size

    def pack_measurements(self, y) -> bytes:
        return self._y.pack(*y)

    def unpack_measurements(self, data: bytes) -> tuple[float, ...]:
        return self._y.unpack(data)

    def pack_controls(self, u) -> bytes:
        return self._u.pack(*u)

    def unpack_controls(self, data: bytes, k: int) -> tuple[float, ...]:
        u = self._u.unpack(data)
        if not all(map(math.isfinite, u)):
            raise NonFiniteValue(f"the raw controller sent {list(u)!r} for step {k}: every value must be finite",
                                 step=k)
        return u
