"""Static stiffness k(x) and pre-sag w(x) of a catenary from a static FE model (thesis 2.2.2).

The thesis took the catenary into the lumped pantograph model as a spring whose stiffness
k(x) is the static stiffness along the span, computed with a static FE model of the real
wire system (a unit load moved slowly along a span), and whose upper end follows the
pre-sag w(x). This module gives both, for the catenaries of data/catenaries.toml or for a
parameter dict, cached in memory and on disk. The model itself is in stitched.py.

    >>> cat = static_catenary("SYT 15/15")
    >>> cat.k_mean, cat.variation          # N/m, (k_max - k_min) / (k_max + k_min)
    >>> k, w = cat.k_at(x), cat.w_at(x)    # periodic in the span, any x along the line

Representative numbers (not from the thesis) with their defaults, all overridable in the
parameter dict: dropper_stiffness 1e6 N/m; steady_arm_stiffness = pull-off force /
steady_arm_length (1 m), i.e. ~200-280 N/m; messenger_support_stiffness inf (fixed);
stitch_tension and stitch_length come from the data file, representative there too.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import tomllib
from dataclasses import dataclass

import numpy as np

from plant_server.data import CATENARIES_FILE
from plant_server.models.fe import static_cache as fe_static_cache
from plant_server.models.fe.stitched import solve_static_catenary
from plant_server.models.presag import DESIGN_FORCE, presag_for_design_force

MODEL_VERSION = "fe_static/2"  # 2: presag in metres (was a fraction of the span)

DEFAULTS = {
    "dropper_stiffness": 1.0e6,  # N/m, EA/l of a ~10 mm2 bronze dropper ~1 m long
    "steady_arm_length": 1.0,  # m, hinge to contact wire (only for the default steady-arm stiffness)
    "messenger_support_stiffness": math.inf,  # N/m; inf = messenger fixed at the supports
}
# steady_arm_stiffness (N/m, vertical, at the registration point) defaults to the geometric
# stiffness of a hinged arm under the pull-off force H it holds: k = H / steady_arm_length,
# H = contact_tension * 4 * zigzag / span (the wire turns by 2 * 2 zigzag / span there).
REQUIRED = (
    "span", "dropper_from_support", "dropper_spacing", "messenger_tension",
    "contact_tension", "contact_mass", "stitch_length", "stitch_tension", "zigzag", "presag",
)
# the parameters the arrays depend on: the cache key
KEYED = (
    "span", "dropper_positions", "messenger_tension", "contact_tension", "contact_mass",
    "stitch_length", "stitch_tension", "presag", "dropper_stiffness", "steady_arm_stiffness",
    "messenger_support_stiffness",
)

__all__ = ["StaticCatenary", "load_catenary_params", "known_catenaries", "static_catenary",
           "normalise_params", "resolve_presag", "clear_memory_cache", "MODEL_VERSION"]


@dataclass(frozen=True, eq=False)
class StaticCatenary:
    """k(x) and w(x) on x = 0..span (equally spaced), with the parameters they came from."""

    span: float
    x: np.ndarray
    k: np.ndarray  # N/m, static stiffness at the contact wire under a unit vertical load
    w: np.ndarray  # m, unloaded contact-wire height relative to the supports (negative = lower)
    params: dict

    @property
    def k_mean(self) -> float:
        """Mean over the span (trapezoidal, x equally spaced)."""
        return float(np.sum(0.5 * (self.k[1:] + self.k[:-1]) * np.diff(self.x)) / self.span)

    @property
    def k_min(self) -> float:
        return float(self.k.min())

    @property
    def k_max(self) -> float:
        return float(self.k.max())

    @property
    def variation(self) -> float:
        return (self.k_max - self.k_min) / (self.k_max + self.k_min)

    def k_at(self, x) -> np.ndarray:
        """k at positions x along the line (periodic in the span, linear interpolation)."""
        return np.interp(np.mod(x, self.span), self.x, self.k)

    def w_at(self, x) -> np.ndarray:
        """w at positions x along the line (periodic in the span, linear interpolation)."""
        return np.interp(np.mod(x, self.span), self.x, self.w)


@functools.lru_cache(maxsize=1)
def _read_data_cached() -> dict:
    with open(CATENARIES_FILE, "rb") as fh:
        data = tomllib.load(fh)
    return {name: table for name, table in data.items() if isinstance(table, dict) and "span" in table}


def _read_data() -> dict:
    return copy.deepcopy(_read_data_cached())


def known_catenaries() -> list[str]:
    """The catenary names of data/catenaries.toml, in file order."""
    return list(_read_data())


def load_catenary_params(name: str) -> dict:
    """The parameter table of a catenary of data/catenaries.toml, with 'name' added."""
    data = _read_data()
    if name not in data:
        raise ValueError(f"unknown catenary {name!r}; known: {', '.join(data)}")
    return {"name": name, **data[name]}


def _dropper_positions(span: float, first: float, spacing) -> list[float]:
    spacing = [float(s) for s in (spacing if isinstance(spacing, (list, tuple)) else [spacing])]
    inner = span - 2.0 * first
    if len(spacing) == 1:  # one spacing, repeated
        n = round(inner / spacing[0])
        if n < 1 or abs(n * spacing[0] - inner) > 1e-6 * span:
            raise ValueError(
                f"dropper_spacing {spacing[0]} does not divide span - 2*dropper_from_support = {inner}"
            )
        spacing = spacing * n
    if any(s <= 0.0 for s in spacing) or abs(sum(spacing) - inner) > 1e-6 * span:
        raise ValueError(
            f"dropper_spacing {spacing} must be positive and sum to span - 2*dropper_from_support = {inner}"
        )
    pos = [first]
    for s in spacing[:-1]:
        pos.append(pos[-1] + s)
    pos.append(span - first)  # exactly symmetric end
    return pos


def normalise_params(params: dict) -> dict:
    """Checked copy of a catenary parameter dict, defaults and 'dropper_positions' filled.

    The droppers come from dropper_from_support + dropper_spacing, or, when given, from
    an explicit 'dropper_positions' list (m from the support, inside the span; it then
    takes precedence, and the other two are not needed).
    """
    explicit = params.get("dropper_positions")
    required = [k for k in REQUIRED if explicit is None or k not in ("dropper_from_support", "dropper_spacing")]
    missing = [key for key in required if key not in params]
    if missing:
        raise ValueError(f"catenary parameters missing: {', '.join(missing)}")
    p = {**DEFAULTS, **params}
    numeric = [key for key in (*required, *DEFAULTS) if key != "dropper_spacing"]
    try:
        for key in numeric:
            p[key] = float(p[key])
        if p.get("steady_arm_stiffness") is None:
            p["steady_arm_stiffness"] = (
                p["contact_tension"] * 4.0 * p["zigzag"] / p["span"] / p["steady_arm_length"]
            )
        p["steady_arm_stiffness"] = float(p["steady_arm_stiffness"])
        drops = None if explicit is None else [float(d) for d in explicit]
    except (TypeError, ValueError, ZeroDivisionError) as exc:
        raise ValueError(f"catenary parameters must be numbers: {exc}") from None
    positive = ("span", "dropper_from_support", "messenger_tension", "contact_tension",
                "dropper_stiffness", "steady_arm_length", "messenger_support_stiffness")
    problems = [key for key in positive if key in numeric and not p[key] > 0.0]
    problems += [key for key in ("contact_mass", "stitch_length", "stitch_tension", "zigzag", "presag",
                                 "steady_arm_stiffness")
                 if not p[key] >= 0.0]
    problems += [key for key in (*numeric, "steady_arm_stiffness")
                 if key != "messenger_support_stiffness" and not math.isfinite(p[key])]
    if problems:
        raise ValueError(f"catenary parameters out of range: {', '.join(sorted(set(problems)))}")
    L = p["span"]
    if drops is None:
        d0 = p["dropper_from_support"]
        if not d0 < 0.5 * L:
            raise ValueError(f"dropper_from_support {d0} must be less than half the span {L}")
        drops = _dropper_positions(L, d0, p["dropper_spacing"])
    elif not (drops and all(0.0 < d < L for d in drops) and all(b - a > 1e-3 for a, b in zip(drops, drops[1:]))):
        raise ValueError(f"dropper_positions {drops} must be increasing (>= 1 mm apart), inside (0, span)")
    p["dropper_positions"] = drops
    if p["stitch_length"] > 0.0:
        half = 0.5 * p["stitch_length"]
        if p["stitch_tension"] <= 0.0:
            raise ValueError("a stitch wire (stitch_length > 0) needs stitch_tension > 0")
        if len(drops) < 2 or not (drops[0] < half and L - drops[-1] < half and half < 0.5 * L):
            raise ValueError(
                f"stitch_length {p['stitch_length']} must reach past the dropper nearest each support "
                f"and be shorter than the span {L}; a stitched span needs two droppers at least"
            )
    return p


def resolve_presag(table: dict) -> tuple[dict, float | None]:
    """(a copy of a static-FE catenary table with `presag` in metres, the design force or
    None). The rule takes k(x) from the FE model of the level wire: the stiffness does not
    depend on the sag."""
    table = dict(table)
    if DESIGN_FORCE not in table:
        return table, None
    name = table.get("name", "catenary")
    force = table.pop(DESIGN_FORCE)
    if "presag" in table:
        raise ValueError(f"{name}: give presag [m] or {DESIGN_FORCE} [N], not both")
    if isinstance(force, bool) or not isinstance(force, (int, float)) or not (math.isfinite(force) and force >= 0.0):
        raise ValueError(f"{name}: {DESIGN_FORCE} must be a number of N >= 0, got {force!r}")
    level = static_catenary({**table, "presag": 0.0})
    table["presag"] = presag_for_design_force(force, float(level.k_at(0.5 * level.span)), float(level.k_at(0.0)))
    return table, float(force)


def canonical_key(p: dict, spans: int, points: int) -> str:
    """The cache key (memory and disk) of the static solution for table `p` on `spans` x `points`."""
    keyed = {key: p[key] for key in KEYED}
    keyed.update(spans=spans, points=points, model=MODEL_VERSION)
    return json.dumps(keyed, sort_keys=True, separators=(",", ":"))


def compute(key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, k, w) solved for a canonical_key, bypassing both caches."""
    keyed = json.loads(key)
    return solve_static_catenary(keyed, keyed["spans"], keyed["points"])


@functools.lru_cache(maxsize=64)
def _arrays(key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    arrays = fe_static_cache.load(key)
    if arrays is None:
        arrays = compute(key)
        fe_static_cache.store(key, arrays)
    for a in arrays:
        a.flags.writeable = False  # shared between callers through the memory cache
    return arrays


def clear_memory_cache() -> None:
    _arrays.cache_clear()


def static_catenary(name_or_params: str | dict, *, spans: int = 5, points: int = 521) -> StaticCatenary:
    """k(x), w(x) of a catenary (a name from data/catenaries.toml, or a parameter dict).

    ``spans`` (odd) spans are modelled and the central one evaluated on ``points``
    equally spaced points from one support (x = 0) to the next (x = span).
    """
    if isinstance(name_or_params, str):
        params = load_catenary_params(name_or_params)
    elif isinstance(name_or_params, dict):
        params = dict(name_or_params)
    else:
        raise TypeError(f"a catenary name or a parameter dict, not {type(name_or_params).__name__}")
    if not (isinstance(spans, int) and spans >= 3 and spans % 2 == 1):
        raise ValueError(f"spans must be an odd integer >= 3, got {spans!r}")
    if not (isinstance(points, int) and points >= 3):
        raise ValueError(f"points must be an integer >= 3, got {points!r}")
    params, design_force = resolve_presag(params)
    for key in ("damping", "damping_factor"):  # the lumped plant's catenary damper: not static
        params.pop(key, None)
    p = normalise_params(params)
    x, k, w = _arrays(canonical_key(p, spans, points))
    if design_force is not None:
        p[DESIGN_FORCE] = design_force
    p.update(spans=spans, points=points, model_version=MODEL_VERSION)
    return StaticCatenary(span=p["span"], x=x, k=k, w=w, params=p)
