"""What a calibration fits and how (pure data and checks; the search is fit.py).

A fit parameter is a pantograph parameter of the set (m1, k1, c2, ...) or, with the prefix
`catenary.`, a catenary rule (CATENARY_RULES: damping_factor, presag_design_force, damping,
presag) that the runs pass as catenary_params and the written parameter file carries as its
[catenary] table (models/pantograph/params.py), so `plant.model = "FILE"` reproduces the fit.
damping_factor and presag_design_force are rules that mean the same on every catenary
(a multiple of the wire's impedance 2 sqrt(T rho); the force under which the pre-sag levels
the contact point's path), so a fitted value transfers; damping [N s/m] and presag [m] are
one catenary's absolute numbers and do not.

Default bounds for the thesis sets, each physical (why):
- catenary.damping_factor 0.25..1.7: the dashpot stands for the energy the line carries away
  as waves. 1 = the contact wire's own impedance 2 sqrt(T rho) (187 N s/m on SYT 7.0/9.8);
  1.7 = the messenger radiating too (its 2 sqrt(T rho) is 130 N s/m there: the two in
  parallel, the most a wire pair can carry away); 0.25 = most of the wave reflected back by
  the droppers and supports before it leaves (a dropper spacing of 9 m is ~0.1 s of travel).
- catenary.presag_design_force 0..150 N: 0 = no pre-sag; a line is designed level under a
  force near the mean contact force of its traffic (68-116 N in Table 3.2): 150 N is above
  every mean force of the table, a path already dished under any pantograph that runs on it.
- k1 1..10 kN/m (when asked for), head suspension (EN 50318 reference 4.2 kN/m; DSA380 9.43 kN/m); below
  ~1 kN/m a force variation of ~+-50 N takes the head through its +-4 cm free stroke.
- c2 20..150 N s/m, frame damper (reference 90): it sets the damping of the low
  (pantograph-catenary) mode; below ~20 N s/m that mode is barely damped, which no
  pantograph maker ships.
The default fit is DEFAULT_FIT: the two catenary rules; c2 stays at the reference 90 N s/m.
Fitted with them on Table 3.2, c2 went to 112 N s/m for no lower cost (3.45 against 3.29
with c2 at 90): the table does not determine it, so it is not fitted. A table of six std
values is ~6 numbers, and the leave-speeds-out check fits on three: two parameters leave
room to be wrong. The std's rise over 175-300 km/h is set by the path the head is made to
follow (pre-sag against the stiffness variation, the damper force of the wire profile moving
under the head); the head's own values (m1, k1, c1: the public EN 50318 reference head) act
above the span-passing band. On a table of the analytic catenary (no rules to fit) the
default is the frame damper c2, which sets the damping of the pantograph-catenary mode in
that band. Not fitted by default: m1 (4..12 kg when asked for), k1, c1 (0..100), the frame
mass m2 and the roof spring k2 (the near-constant-force air spring), the roll inertia j1 and
the unit half-distance b (public head geometry).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from plant_server.calibration.stat_table import StatTable
from plant_server.models.catenary import catenary_from_name, merge_params
from plant_server.models.pantograph.params import CATENARY_RULES, load_params

__all__ = ["FitParam", "FitSettings", "WEIGHTS", "EXTREMES", "CATENARY_PREFIX", "THESIS_BOUNDS",
           "PANTOGRAPH_BOUNDS", "DEFAULT_FIT", "BOUND_TOL", "default_fit_params", "check_settings", "split_values",
           "catenary_start", "is_catenary"]

WEIGHTS = {"std": 1.0, "max": 0.2, "min": 0.2}
EXTREMES = ("auto", "stat", "raw")
CATENARY_PREFIX = "catenary."
BOUND_TOL = 1e-3  # a fitted value within this fraction of its range from a bound is "on the bound"
TRANSFERABLE = ("damping_factor", "presag_design_force")

CATENARY_BOUNDS = {"catenary.damping_factor": (0.25, 1.7), "catenary.presag_design_force": (0.0, 150.0)}
PANTOGRAPH_BOUNDS = {"m1": (4.0, 12.0), "k1": (1000.0, 10000.0), "c1": (0.0, 100.0), "c2": (20.0, 150.0)}
THESIS_BOUNDS = {**CATENARY_BOUNDS, **PANTOGRAPH_BOUNDS}
DEFAULT_FIT = ("catenary.damping_factor", "catenary.presag_design_force")
ANALYTIC_FIT = ("c2",)  # a table on the analytic catenary: no catenary rule applies
THESIS_SETS = ("thesis-2mass", "thesis-3mass")


@dataclass(frozen=True)
class FitParam:
    name: str
    lo: float
    hi: float
    start: float


@dataclass(frozen=True)
class FitSettings:
    model: str = "thesis-2mass"
    params: tuple[FitParam, ...] = ()
    overrides: dict = field(default_factory=dict)  # fixed values for other parameters (catenary.* too)
    actuator: str = "none"
    spans: int = 8  # evaluated spans per speed
    skip_spans: int = 2
    dt: float = 1e-3
    substeps: int = 1
    filter_hz: float = 20.0
    weights: dict = field(default_factory=lambda: dict(WEIGHTS))
    extremes: str = "auto"
    max_evals: int = 80
    starts: int = 16
    local_starts: int = 2
    workers: int = 2
    seed: int = 0


def is_catenary(name: str) -> bool:
    return name.startswith(CATENARY_PREFIX)


def split_values(values: dict) -> tuple[dict, dict]:
    """(pantograph overrides, catenary rules without the prefix) of a flat name -> value dict."""
    pan = {k: v for k, v in values.items() if not is_catenary(k)}
    cat = {k[len(CATENARY_PREFIX):]: v for k, v in values.items() if is_catenary(k)}
    return pan, cat


def run_catenary_params(table: StatTable, model: str, values: dict) -> dict:
    """The catenary_params of a run: the table's, then the set's own rules (as make_plant
    would apply them), then the fixed and fitted catenary values (those win)."""
    rules = dict(load_params(model, split_values(values)[0]).catenary_rules)
    return merge_params(merge_params(rules, dict(table.catenary_params)), split_values(values)[1])


def catenary_start(table: StatTable, model: str, name: str, values: dict | None = None) -> float:
    """The value a catenary rule has for this table's catenary before the fit."""
    key = name[len(CATENARY_PREFIX):]
    params = run_catenary_params(table, model, values or {})
    if key in params:
        return float(params[key])
    cat = catenary_from_name(table.catenary, params)
    d = cat.describe()
    if key == "damping_factor":
        return 1.0
    if key == "damping":
        return float(d["damping"])
    if key == "presag":
        return float(d.get("presag_max", d.get("presag", 0.0)))
    return float(d.get("presag_design_force") or 0.0)


def default_fit_params(model: str, overrides: dict | None = None,
                       table: StatTable | None = None) -> tuple[FitParam, ...]:
    """The physical defaults (module docstring): for the thesis sets the catenary's damping
    factor and pre-sag design force (c2 on the analytic catenary); for other sets also k1 and
    the roof damper, bounds scaled from the set's values."""
    overrides = dict(overrides or {})
    pan_over, _ = split_values(overrides)
    p = load_params(model, pan_over)
    values = dict(p.values)
    no_rules = table is None or table.catenary == "analytic"  # rules apply to the named catenaries only
    if model in THESIS_SETS:
        bounds = {k: THESIS_BOUNDS[k] for k in (ANALYTIC_FIT if no_rules else DEFAULT_FIT)}
    else:
        roof_c = f"c{p.n_bodies}"
        bounds = {**CATENARY_BOUNDS, "k1": (0.25 * values["k1"], 2.5 * values["k1"]),
                  roof_c: (0.2 * values[roof_c], max(150.0, 2.0 * values[roof_c]))}
    if no_rules:
        bounds = {k: v for k, v in bounds.items() if not is_catenary(k)}
    out = []
    for k, (lo, hi) in bounds.items():
        start = catenary_start(table, model, k, overrides) if is_catenary(k) else values[k]
        out.append(FitParam(k, lo, hi, min(max(start, lo), hi)))
    return tuple(p for p in out if p.name not in overrides)


def _check_catenary(settings: FitSettings, table: StatTable, problems: list[str]) -> None:
    names = [p.name for p in settings.params] + list(settings.overrides)
    for name in names:
        if not is_catenary(name):
            continue
        key = name[len(CATENARY_PREFIX):]
        if table.catenary == "analytic":
            problems.append(f"fit.{name}: the analytic catenary takes its parameters from the table's "
                            "catenary_params; catenary rules are fitted on the named catenaries "
                            "('SYT 7.0/9.8', 'SYT 15/15')")
        elif key not in CATENARY_RULES:
            problems.append(f"fit.{name}: not a catenary rule; allowed: "
                            + ", ".join(CATENARY_PREFIX + k for k in CATENARY_RULES))
    keys = {n[len(CATENARY_PREFIX):] for n in names if is_catenary(n)}
    for pair in (("damping", "damping_factor"), ("presag", "presag_design_force")):
        if set(pair) <= keys:
            problems.append(f"fit: catenary.{pair[0]} and catenary.{pair[1]} say one thing two ways; give one")


def check_settings(settings: FitSettings, table: StatTable) -> list[str]:
    """Problems with the fit set-up (unknown names, bad bounds), all at once."""
    problems = []
    if not settings.params:
        problems.append("fit: no parameters to fit")
    names = [p.name for p in settings.params]
    for dup in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"fit.{dup}: given twice")
    for p in settings.params:
        if p.name in ("preload", "static_uplift"):
            problems.append(f"fit.{p.name}: the preload is the table's ({table.preload:g} N), not a fit parameter")
        elif p.name in settings.overrides:
            problems.append(f"fit.{p.name}: also fixed in overrides; give it once")
        elif not (math.isfinite(p.lo) and math.isfinite(p.hi) and p.lo < p.hi):
            problems.append(f"fit.{p.name}: bounds {p.lo:g}:{p.hi:g} must be finite with lo < hi")
        elif not p.lo <= p.start <= p.hi:
            problems.append(f"fit.{p.name}: start {p.start:g} lies outside {p.lo:g}:{p.hi:g}")
    if "preload" in settings.overrides or "static_uplift" in settings.overrides:
        problems.append(f"overrides.preload: the preload is the table's ({table.preload:g} N)")
    _check_catenary(settings, table, problems)
    if problems:
        return problems
    for corner in ("lo", "hi", "start"):
        values = {**settings.overrides, **{p.name: getattr(p, corner) for p in settings.params}}
        try:
            load_params(settings.model, split_values(values)[0])
            if any(is_catenary(k) for k in values):
                catenary_from_name(table.catenary, run_catenary_params(table, settings.model, values))
        except ValueError as exc:
            problems.append(f"fit ({corner} values): {exc}")
            break
    for key, w in settings.weights.items():
        if key not in WEIGHTS or not (isinstance(w, (int, float)) and w >= 0 and math.isfinite(w)):
            problems.append(f"weights.{key}: allowed std, max, min with weights >= 0, got {w!r}")
    if settings.extremes not in EXTREMES:
        problems.append(f"extremes: {settings.extremes!r} is not one of {', '.join(EXTREMES)}")
    for key, lo in (("spans", 1), ("skip_spans", 0), ("substeps", 1), ("max_evals", 1), ("starts", 0),
                    ("local_starts", 0), ("workers", 1), ("seed", 0)):
        v = getattr(settings, key)
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            problems.append(f"{key}: expected an integer >= {lo}, got {v!r}")
    if not (isinstance(settings.dt, (int, float)) and 1e-6 <= settings.dt <= 0.01):
        problems.append(f"dt: {settings.dt!r} s is out of range 1e-6..0.01")
    return problems


def transferable(name: str) -> bool:
    """A catenary value that means the same on every catenary (see the module docstring)."""
    return not is_catenary(name) or name[len(CATENARY_PREFIX):] in TRANSFERABLE
