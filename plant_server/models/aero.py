"""Aerodynamic uplift F1(v) on the pantograph.

thesis-table: the thesis's uplift per driving direction (data/thesis_tables.toml
[aero_uplift], derived from its steady-state tables as mean contact force - preload).
Linear interpolation inside the table; below its first speed the force scales with v^2
down to 0 at standstill; above its last speed it goes on as v^2 * F(v_last) / v_last^2
(uplift is dynamic pressure times a coefficient, hence v^2 at the ends).
polynomial: a formula in v [km/h] from the parameter set (DSA380).
none: no aerodynamic force (EN 50318 reference case).
"""

from __future__ import annotations

import bisect
import functools
import tomllib
from dataclasses import dataclass

from plant_server.data import THESIS_TABLES_FILE

DIRECTIONS = ("open", "closed")
KMH = 3.6  # (km/h) / (m/s)

__all__ = ["AeroUplift", "make_aero", "thesis_table", "DIRECTIONS"]


@functools.cache
def thesis_table(direction: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(speeds [km/h], uplift [N]) for 'open' or 'closed' knee."""
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown driving direction {direction!r}; allowed: {', '.join(DIRECTIONS)}")
    with open(THESIS_TABLES_FILE, "rb") as fh:
        table = tomllib.load(fh)["aero_uplift"]
    speeds = tuple(float(v) for v in table["speed"])
    forces = tuple(float(f) for f in table[f"{direction}_knee"])
    if len(speeds) != len(forces) or list(speeds) != sorted(speeds) or speeds[0] <= 0.0:
        raise ValueError(f"{THESIS_TABLES_FILE}: [aero_uplift] speed/{direction}_knee are not a valid table")
    return speeds, forces


@dataclass(frozen=True)
class AeroUplift:
    """F1(v): call with v in m/s, returns N (positive up)."""

    kind: str  # none | thesis-table | polynomial
    speeds_kmh: tuple[float, ...] = ()
    forces: tuple[float, ...] = ()
    coeffs: tuple[float, ...] = ()  # polynomial in v [km/h], lowest power first

    def __call__(self, v_ms: float) -> float:
        v = v_ms * KMH
        if self.kind == "none":
            return 0.0
        if self.kind == "polynomial":
            total = 0.0
            for c in reversed(self.coeffs):  # Horner
                total = total * v + c
            return total
        s, f = self.speeds_kmh, self.forces
        va = abs(v)
        if va <= s[0]:
            return f[0] * (va / s[0]) ** 2
        if va >= s[-1]:
            return f[-1] * (va / s[-1]) ** 2
        i = bisect.bisect_right(s, va) - 1
        return f[i] + (f[i + 1] - f[i]) * (va - s[i]) / (s[i + 1] - s[i])

    def as_dict(self) -> dict:
        return {"kind": self.kind, "speeds_kmh": list(self.speeds_kmh), "forces": list(self.forces),
                "coeffs": list(self.coeffs)}


def make_aero(kind: str, direction: str = "closed", coeffs: tuple[float, ...] = ()) -> AeroUplift:
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown driving direction {direction!r}; allowed: {', '.join(DIRECTIONS)}")
    if kind == "none":
        return AeroUplift("none")
    if kind == "thesis-table":
        speeds, forces = thesis_table(direction)
        return AeroUplift("thesis-table", speeds, forces)
    if kind == "polynomial":
        return AeroUplift("polynomial", coeffs=tuple(coeffs))
    raise ValueError(f"unknown aero kind {kind!r}; allowed: none, thesis-table, polynomial")
