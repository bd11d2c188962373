"""Train speed v(t) and position x(t) along the track.

Constant speed, or a piecewise-linear profile [(t_s, v_kmh), ...] held constant before
its first and after its last point. x(t) is the exact integral of v(t), in closed form
per segment from precomputed distances at the breakpoints: nothing is accumulated, so
x at step k does not depend on how many steps came before.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from .aero import KMH

__all__ = ["ConstantSpeed", "SpeedProfile", "make_speed"]


@dataclass(frozen=True)
class ConstantSpeed:
    v: float  # m/s
    t0: float = 0.0
    x0: float = 0.0
    constant: bool = True

    def position(self, t: float) -> float:
        return self.x0 + self.v * (t - self.t0)

    def velocity(self, t: float) -> float:
        return self.v

    def describe(self) -> dict:
        return {"kind": "constant", "v_kmh": self.v * KMH, "x0": self.x0}


class SpeedProfile:
    """Piecewise-linear v(t) through points (t_i, v_i) [s, m/s]; x(t0) = x0."""

    constant = False

    def __init__(self, points_kmh, t0: float = 0.0, x0: float = 0.0):
        pts = [(float(t), float(v) / KMH) for t, v in points_kmh]
        if not pts:
            raise ValueError("speed_profile needs at least one [t_s, v_kmh] point")
        ts = [t for t, _ in pts]
        if any(not (math.isfinite(t) and math.isfinite(v)) for t, v in pts):
            raise ValueError("speed_profile values must be finite")
        if any(b <= a for a, b in zip(ts, ts[1:])):
            raise ValueError(f"speed_profile times must increase strictly, got {ts}")
        self.points_kmh = [(t, v * KMH) for t, v in pts]
        self.ts, self.vs = ts, [v for _, v in pts]
        # slopes and distance from ts[0] at each breakpoint (trapezoids: exact for linear v)
        self.acc = [(v1 - v0) / (t1 - t0_) for (t0_, v0), (t1, v1) in zip(pts, pts[1:])]
        self.dist = [0.0]
        for (ta, va), (tb, vb) in zip(pts, pts[1:]):
            self.dist.append(self.dist[-1] + 0.5 * (va + vb) * (tb - ta))
        self.t0, self.x0 = float(t0), float(x0)
        self._offset = self.x0 - self._distance(self.t0)

    def _distance(self, t: float) -> float:
        """Distance travelled from ts[0] (negative before it)."""
        ts, vs = self.ts, self.vs
        if t <= ts[0]:
            return vs[0] * (t - ts[0])
        if t >= ts[-1]:
            return self.dist[-1] + vs[-1] * (t - ts[-1])
        i = bisect.bisect_right(ts, t) - 1
        tau = t - ts[i]
        return self.dist[i] + vs[i] * tau + 0.5 * self.acc[i] * tau * tau

    def position(self, t: float) -> float:
        return self._offset + self._distance(t)

    def velocity(self, t: float) -> float:
        ts, vs = self.ts, self.vs
        if t <= ts[0]:
            return vs[0]
        if t >= ts[-1]:
            return vs[-1]
        i = bisect.bisect_right(ts, t) - 1
        return vs[i] + self.acc[i] * (t - ts[i])

    def describe(self) -> dict:
        return {"kind": "profile", "points_kmh": [[t, v] for t, v in self.points_kmh], "x0": self.x0}


def make_speed(speed_kmh=None, speed_profile=None, t0: float = 0.0, x0: float = 0.0):
    if (speed_kmh is None) == (speed_profile is None):
        raise ValueError("give exactly one of speed_kmh (a number, km/h) or speed_profile ([[t_s, v_kmh], ...])")
    if speed_profile is not None:
        try:
            return SpeedProfile(speed_profile, t0, x0)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bad speed_profile: {exc}") from None
    v = float(speed_kmh)
    if not math.isfinite(v):
        raise ValueError(f"speed_kmh must be finite, got {speed_kmh!r}")
    return ConstantSpeed(v / KMH, float(t0), float(x0))
