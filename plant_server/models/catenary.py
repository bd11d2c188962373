"""The catenary as the lumped model sees it (thesis 2.2.2): k(x), w(x), y(x) and a damper.

k(x): static stiffness at the contact point; w(x): unloaded contact-wire height relative
to the supports (pre-sag, negative = lower); y(x): stagger, +-zigzag at the supports,
linear in between, alternating span to span (y(0) = +zigzag); `damping` [N s/m]: a
dashpot in parallel with k(x), acting on the rate at which the wire point under the head
is pushed up (models/dynamics.py). It stands for the energy the line carries away as
waves; its order is the impedance a tensioned wire offers a point force, 2 sqrt(T rho)
(waves leave both ways), which is the default for the FE-tabulated catenaries (contact
wire only: the messenger follows through the droppers with a delay); `damping_factor`
scales that default (so that one fitted factor means the same on every catenary), or
`damping` gives the damper in N s/m. It acts on the full slope of w(x), the kinks the
scallops make at every dropper included: the finite-element plant (fe:SYT 7.0/9.8, thesis-2mass,
140 km/h) has 10.0 N RMS above 3.5 span harmonics against 6.4 N below, this model 8.8 and 7.9 N;
a slope averaged over a dropper bay (tried) left 2.9 N above
(tests/plant_server/validation/test_lumped_dropper_content.py).

Pre-sag `presag` is always metres (the wire's depth at mid-span below the supports). Or
it follows a design rule: `presag_design_force` F_d [N] gives the pre-sag that makes the
static uplift under F_d level along the span, p = F_d (1/k_mid - 1/k_support) (the
thesis, 2.2.2: pre-sag is put in to reduce the stiffness variation at mid-span).

`wire_stiffness` k_w [N/m]: the contact wire's local stiffness, the part of 1/k(x) that is
the wire bending between its droppers, which the 3-mass model's contact reaches first
(the head meets the wire, not the modal mass: models/pantograph/chain.py, docs/validation.md
"The contact"). A point force at xi in a bay of length a between droppers held still meets
T a / (xi (a - xi)); its compliance averaged over the bay is a / (6 T), so the default is
k_w = 6 T / a with a = span / droppers per span (wire_local_stiffness): 9.7 kN/m on SYT 15/15,
6.9 kN/m on SYT 7.0/9.8, 4.8 and 5.0 times their mean stiffness. The analytic catenary has no
wires: its default is WIRE_TO_MEAN = 5 times k0, the ratio of the named catenaries.

describe() carries k(x) and w(x) on the same points over one span (x, k, w), for the
controllers' designs. `at(x)` gives (k, w, y) in one call and `at_with_slopes(x)` adds dw/dx and dy/dx (the
wire's vertical speed under a moving head is -dw/dx v): they run in the integrator's inner
loop, so they are plain float arithmetic, no numpy.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from plant_server.models.presag import DESIGN_FORCE, presag_for_design_force

__all__ = ["AnalyticCatenary", "TabulatedCatenary", "catenary_from_name", "stagger", "FE_NAMES",
           "wire_impedance", "wave_speed", "wire_local_stiffness", "merge_params", "ALTERNATIVES"]

FE_NAMES = ("SYT 7.0/9.8", "SYT 15/15")
ANALYTIC_KEYS = ("k0", "alpha", "span", "zigzag", "presag", "presag_design_force", "damping", "wire_stiffness")
TABLE_POINTS = 200  # at most this many points of k(x) in describe()
# keys that say one thing two ways: giving one replaces the other
ALTERNATIVES = (("presag", DESIGN_FORCE), ("damping", "damping_factor"))
WIRE_TO_MEAN = 5.0  # analytic catenary: k_w / k0 (SYT 15/15: 4.8, SYT 7.0/9.8: 5.0)


def merge_params(table: dict, overrides: dict) -> dict:
    """A catenary table updated by overrides, where an override given one way (say
    presag_design_force) replaces the table's value given the other way (presag)."""
    merged = {**table, **overrides}
    for group in ALTERNATIVES:
        given = [key for key in group if key in overrides]
        if len(given) == 1:
            for key in group:
                if key != given[0]:
                    merged.pop(key, None)
    return merged


def wire_impedance(tension: float, mass_per_length: float) -> float:
    """2 sqrt(T rho) [N s/m]: the force per unit vertical speed a point load meets on a long
    tensioned wire (a wave leaves each way, each with impedance sqrt(T rho))."""
    return 2.0 * math.sqrt(tension * mass_per_length)


def wave_speed(tension: float, mass_per_length: float) -> float:
    """sqrt(T / rho) [m/s]: the speed of transverse waves on a tensioned wire."""
    return math.sqrt(tension / mass_per_length)


def wire_local_stiffness(tension: float, span: float, droppers_per_span: int) -> float:
    """6 T / a [N/m], a = span / droppers_per_span: the contact wire's stiffness against a point
    force between two droppers held still, from its compliance averaged over the bay (a / 6T)."""
    return 6.0 * tension * droppers_per_span / span


def _check_wire_stiffness(value, k_max: float, where: str) -> float:
    if value is None:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > k_max or math.isnan(value):
        raise ValueError(f"{where}: wire_stiffness must be a number [N/m] above the largest catenary "
                         f"stiffness {k_max:.1f} N/m (it is a part of it), got {value!r}")
    return float(value)


def stagger(x: float, span: float, zigzag: float) -> tuple[float, float]:
    """(y, dy/dx): triangle wave, +zigzag at even supports, -zigzag at odd ones."""
    p = (x / span) % 2.0
    if p < 1.0:
        return zigzag * (1.0 - 2.0 * p), -2.0 * zigzag / span
    return zigzag * (2.0 * p - 3.0), 2.0 * zigzag / span


@dataclass(frozen=True)
class AnalyticCatenary:
    """k(x) = k0 (1 + alpha cos 2 pi x / L); parabolic pre-sag of depth `presag` [m] at mid-span
    (or the one `presag_design_force` [N] asks for); `damping` [N s/m] parallel to k(x);
    `wire_stiffness` [N/m] the wire's local stiffness (default WIRE_TO_MEAN k0)."""

    k0: float = 2000.0
    alpha: float = 0.3
    span: float = 65.0
    zigzag: float = 0.3
    presag: float | None = None
    presag_design_force: float | None = None
    damping: float = 0.0
    wire_stiffness: float | None = None  # k_w [N/m]; None: WIRE_TO_MEAN * k0
    kind: str = field(default="analytic", init=False)

    def __post_init__(self):
        bad = [n for n in ("k0", "span") if not (getattr(self, n) > 0.0 and math.isfinite(getattr(self, n)))]
        bad += [n for n in ("zigzag", "presag", "presag_design_force", "damping")
                if getattr(self, n) is not None and not (getattr(self, n) >= 0.0 and math.isfinite(getattr(self, n)))]
        if not (0.0 <= self.alpha < 1.0):
            bad.append("alpha (0 <= alpha < 1)")
        if bad:
            raise ValueError(f"analytic catenary parameters out of range: {', '.join(bad)}")
        if self.presag is not None and self.presag_design_force is not None:
            raise ValueError("analytic catenary: give presag [m] or presag_design_force [N], not both")
        if self.presag_design_force is not None:
            k_mid, k_sup = self.k0 * (1.0 - self.alpha), self.k0 * (1.0 + self.alpha)
            object.__setattr__(self, "presag", presag_for_design_force(self.presag_design_force, k_mid, k_sup))
        elif self.presag is None:
            object.__setattr__(self, "presag", 0.0)
        k_w = WIRE_TO_MEAN * self.k0 if self.wire_stiffness is None else self.wire_stiffness
        object.__setattr__(self, "wire_stiffness", _check_wire_stiffness(
            k_w, self.k0 * (1.0 + self.alpha), "analytic catenary"))

    @property
    def k_mean(self) -> float:
        return self.k0

    def at(self, x: float) -> tuple[float, float, float]:
        L = self.span
        s = (x % L) / L
        y = stagger(x, L, self.zigzag)[0]
        return (self.k0 * (1.0 + self.alpha * math.cos(2.0 * math.pi * s)),
                -4.0 * self.presag * s * (1.0 - s), y)

    def at_with_slopes(self, x: float) -> tuple[float, float, float, float, float]:
        L = self.span
        s = (x % L) / L
        y, dy = stagger(x, L, self.zigzag)
        return (self.k0 * (1.0 + self.alpha * math.cos(2.0 * math.pi * s)),
                -4.0 * self.presag * s * (1.0 - s), y, -4.0 * self.presag * (1.0 - 2.0 * s) / L, dy)

    def table(self, points: int = TABLE_POINTS) -> tuple[list[float], list[float]]:
        xs = np.linspace(0.0, self.span, points)
        return [float(x) for x in xs], [self.at(float(x))[0] for x in xs]

    def describe(self) -> dict:
        xs, ks = self.table()
        return {"kind": self.kind, "span": self.span, "k_mean": self.k_mean, "k0": self.k0,
                "alpha": self.alpha, "zigzag": self.zigzag, "presag": self.presag,
                "presag_design_force": self.presag_design_force, "damping": self.damping,
                "wire_stiffness": self.wire_stiffness if math.isfinite(self.wire_stiffness) else None,
                "x": xs, "k": ks,
                "w": [self.at(x)[1] for x in xs]}


class TabulatedCatenary:
    """k(x), w(x) tabulated over one span, periodic in x mod span, linearly interpolated.

    Lookup is O(1) on an equally spaced grid from 0 to span (what the FE model gives),
    bisection otherwise. Tables not covering [0, span] are closed periodically.
    """

    kind = "tabulated"

    def __init__(self, span, x, k, w, zigzag: float = 0.3, name: str = "tabulated", damping: float = 0.0,
                 presag_design_force: float | None = None, wave_speed: float | None = None,
                 wire_stiffness: float | None = None, droppers: tuple[float, ...] = ()):
        x, k, w = (np.asarray(a, dtype=float) for a in (x, k, w))
        span, zigzag = float(span), float(zigzag)
        if not (x.ndim == 1 and x.shape == k.shape == w.shape and x.size >= 2):
            raise ValueError("tabulated catenary: x, k, w must be 1-D arrays of equal length >= 2")
        if not (span > 0.0 and zigzag >= 0.0 and np.all(np.isfinite(np.r_[x, k, w]))):
            raise ValueError("tabulated catenary: span > 0, zigzag >= 0 and finite tables needed")
        if np.any(np.diff(x) <= 0.0) or x[0] < 0.0 or x[-1] > span:
            raise ValueError("tabulated catenary: x must increase strictly and lie within [0, span]")
        if np.any(k <= 0.0):
            raise ValueError("tabulated catenary: k must be positive")
        if not (math.isfinite(damping) and damping >= 0.0):
            raise ValueError(f"tabulated catenary: damping must be >= 0 N s/m, got {damping!r}")
        if x[-1] < span:  # close the period: the value at x0 + span is the value at x0
            x, k, w = np.r_[x, x[0] + span], np.r_[k, k[0]], np.r_[w, w[0]]
        if x[0] > 0.0:  # the value at 0 is the value at span
            x, k, w = np.r_[0.0, x], np.r_[np.interp(span, x, k), k], np.r_[np.interp(span, x, w), w]
        self.span, self.zigzag, self.name = span, zigzag, name
        self.damping, self.presag_design_force = float(damping), presag_design_force
        self.wave_speed = None if wave_speed is None else float(wave_speed)  # contact wire's, m/s (validity.py)
        self.x, self.k, self.w = x, k, w
        self._xs, self._ks, self._ws = x.tolist(), k.tolist(), w.tolist()
        dx = np.diff(x)
        self._uniform = bool(x[0] == 0.0 and x[-1] == span and np.allclose(dx, dx[0], rtol=1e-9, atol=0.0))
        self._inv_dx = (len(x) - 1) / span
        self._last = len(x) - 2
        # mean of the interpolant over exactly one period [0, span]
        xm = np.r_[x[x < span], span]
        km = np.interp(xm, x, k)
        self.k_mean = float(np.sum(0.5 * (km[1:] + km[:-1]) * np.diff(xm)) / span)
        self.wire_stiffness = _check_wire_stiffness(wire_stiffness, float(k.max()), f"catenary {name!r}")
        self.droppers = tuple(float(d) for d in droppers)  # m from the support, within one span

    def _segment(self, s: float) -> tuple[int, float]:
        if self._uniform:
            pos = s * self._inv_dx
            i = int(pos)
            if i > self._last:
                i = self._last
            return i, pos - i
        xs = self._xs
        i = bisect.bisect_right(xs, s) - 1
        i = 0 if i < 0 else (self._last if i > self._last else i)
        return i, (s - xs[i]) / (xs[i + 1] - xs[i])

    def at(self, x: float) -> tuple[float, float, float]:
        L = self.span
        i, f = self._segment(x % L)
        ks, ws = self._ks, self._ws
        y = stagger(x, L, self.zigzag)[0]
        return ks[i] + f * (ks[i + 1] - ks[i]), ws[i] + f * (ws[i + 1] - ws[i]), y

    def at_with_slopes(self, x: float) -> tuple[float, float, float, float, float]:
        L = self.span
        i, f = self._segment(x % L)
        ks, ws, xs = self._ks, self._ws, self._xs
        y, dy = stagger(x, L, self.zigzag)
        dw = ws[i + 1] - ws[i]
        return ks[i] + f * (ks[i + 1] - ks[i]), ws[i] + f * dw, y, dw / (xs[i + 1] - xs[i]), dy

    def table(self, points: int = TABLE_POINTS) -> tuple[list[float], list[float]]:
        if len(self._xs) <= points:
            return list(self._xs), list(self._ks)
        xs = np.linspace(0.0, self.span, points)
        return [float(x) for x in xs], [self.at(float(x))[0] for x in xs]

    def describe(self) -> dict:
        xs, ks = self.table()
        return {"kind": self.kind, "name": self.name, "span": self.span, "k_mean": self.k_mean,
                "zigzag": self.zigzag, "k_min": float(self.k.min()), "k_max": float(self.k.max()),
                "presag_max": float(-self.w.min()), "damping": self.damping,
                "wire_stiffness": self.wire_stiffness if math.isfinite(self.wire_stiffness) else None,
                "presag_design_force": self.presag_design_force, "wave_speed": self.wave_speed, "x": xs, "k": ks,
                "w": [self.at(x)[1] for x in xs]}


def catenary_from_name(name: str, params_override: dict | None = None):
    """'analytic' -> AnalyticCatenary(**params); 'SYT 7.0/9.8', 'SYT 15/15', 'fe:<name>' ->
    TabulatedCatenary from the static FE model (params override its parameter table;
    `damping` and `presag_design_force` are read here, the rest goes to the FE model)."""
    params = dict(params_override or {})
    if name == "analytic":
        unknown = sorted(set(params) - set(ANALYTIC_KEYS))
        if unknown:
            raise ValueError(f"unknown analytic catenary parameter(s) {', '.join(map(repr, unknown))}; "
                             f"allowed: {', '.join(ANALYTIC_KEYS)}")
        try:
            return AnalyticCatenary(**{k: float(v) for k, v in params.items()})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"analytic catenary: {exc}") from None
    fe_name = name[3:] if name.startswith("fe:") else name
    if not name.startswith("fe:") and fe_name not in FE_NAMES:
        raise ValueError(f"unknown catenary {name!r}; allowed: 'analytic', "
                         f"{', '.join(repr(n) for n in FE_NAMES)}, or 'fe:<name>'")
    from plant_server.models.fe import static as fe_static  # lazy: the FE model (and its cache) only when asked for

    table = merge_params(fe_static.load_catenary_params(fe_name), params)
    damping, factor = table.pop("damping", None), table.pop("damping_factor", None)
    wire_k = table.pop("wire_stiffness", None)
    table, design_force = fe_static.resolve_presag(table)
    static = fe_static.static_catenary(table)
    if damping is not None and factor is not None:
        raise ValueError(f"catenary {name!r}: give damping [N s/m] or damping_factor, not both")
    if damping is None:
        factor = 1.0 if factor is None else factor
        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not (math.isfinite(factor) and factor >= 0):
            raise ValueError(f"catenary {name!r}: damping_factor must be a number >= 0, got {factor!r}")
        damping = factor * wire_impedance(static.params["contact_tension"], static.params["contact_mass"])
    zigzag = float(static.params.get("zigzag", 0.3))
    if wire_k is None:
        wire_k = wire_local_stiffness(static.params["contact_tension"], static.span,
                                      len(static.params["dropper_positions"]))
    try:
        return TabulatedCatenary(static.span, static.x, static.k, static.w, zigzag, name=name,
                                 damping=float(damping), presag_design_force=design_force,
                                 wave_speed=wave_speed(static.params["contact_tension"], static.params["contact_mass"]),
                                 wire_stiffness=wire_k, droppers=tuple(static.params["dropper_positions"]))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"catenary {name!r}: {exc}") from None
