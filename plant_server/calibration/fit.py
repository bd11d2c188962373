"""Fit pantograph parameters and catenary rules (settings.py says which, and their bounds)
to a table of steady-state contact-force statistics (pure: no command line, no files
written; `plant_server.commands.calibrate` is the command).

What is fitted, and why: the mean contact force of a steady run with no loss of contact
is preload + aerodynamic uplift (static equilibrium), and the aerodynamic table is itself
derived from the thesis's means, so the mean is an input here and only *checked*. The
residuals are, per speed, in N,

    w_std (std_sim - std_tab),  w_max (max_sim - max_tab),  w_min (min_sim - min_tab)

and the cost is 0.5 * sum(r^2) (scipy's convention). When the table's max/min are
exactly mean +- 3 std (Table 3.2's are: the thesis reports the statistical extremes),
``extremes = "auto"`` compares them with our stat_max/stat_min; "raw" forces the
filtered max/min, "stat" forces mean +- 3 std.

Search, deterministic and bounded by ``max_evals`` parameter sets (one set = one run per
speed of the table): the start point plus ``starts`` scrambled Sobol points (seeded) in
the bounds, then bounded least squares (scipy.optimize.least_squares, 'trf') from the
best ``local_starts`` of them, with a forward-difference Jacobian whose columns are
simulated in parallel. Runs go over a ProcessPoolExecutor (one task = one speed of one
parameter set), in-process plants (plant_server/calibration/steady.py), no sockets. The best set
ever simulated is the result. A set whose run cannot start (the static equilibrium the run
starts from does not exist, e.g. a catenary damper force above the static force where the
wire profile moves under the head) counts as far off (FAILED_RESIDUAL) and is listed.
"""
from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from plant_server.calibration.settings import (BOUND_TOL, EXTREMES, WEIGHTS, FitParam, FitSettings,
                                               check_settings, default_fit_params, run_catenary_params,
                                               split_values)
from plant_server.calibration.stat_table import StatTable
from plant_server.calibration.steady import simulate_many, steady_stats_or_error

__all__ = ["FitParam", "FitSettings", "FitResult", "default_fit_params", "check_settings", "fit", "Evaluator",
           "WEIGHTS", "EXTREMES", "run_cases", "at_bounds"]

FD_STEP = 1e-3  # forward-difference step in the normalised coordinates (fraction of the range)
# a set whose run cannot start (no static equilibrium) gets this residual per table value, in
# units of the table's std: far worse than any set that runs, so the search moves away
FAILED_RESIDUAL = 10.0


# ---------------------------------------------------------------------- objective
class BudgetExhausted(Exception):
    pass


class Evaluator:
    """Simulates parameter sets (normalised vectors u in [0, 1]^n) at every table speed;
    counts them, remembers each, keeps the best."""

    def __init__(self, table: StatTable, settings: FitSettings, pool=None):
        self.table, self.s, self.pool = table, settings, pool
        self.lo = np.array([p.lo for p in settings.params])
        self.hi = np.array([p.hi for p in settings.params])
        self.stat = settings.extremes == "stat" or (settings.extremes == "auto" and table.extremes_are_statistical())
        self.weights = {**WEIGHTS, **settings.weights}
        self.count, self.limit = 0, settings.max_evals
        self.memo: dict[bytes, tuple[np.ndarray, list[dict]]] = {}
        self.best: tuple[float, np.ndarray, list[dict]] | None = None
        self.history: list[float] = []  # cost of each simulated set, in order
        self.failed: list[tuple[dict, str]] = []  # sets whose runs could not start, and why

    def values(self, u) -> dict:
        x = self.lo + np.clip(np.asarray(u, float), 0.0, 1.0) * (self.hi - self.lo)
        return {p.name: float(v) for p, v in zip(self.s.params, x)}

    def normalise(self, values: dict) -> np.ndarray:
        return np.array([(values[p.name] - p.lo) / (p.hi - p.lo) for p in self.s.params])

    def cases(self, u) -> list[dict]:
        return run_cases(self.table, self.s, self.values(u))

    def residuals(self, stats: list[dict]) -> np.ndarray:
        w, r = self.weights, []
        kmax, kmin = ("stat_max", "stat_min") if self.stat else ("max", "min")
        for st, (_, _, s, mx, mn) in zip(stats, self.table.rows()):
            if "error" in st:  # the run could not start: a large, smooth-free penalty
                r += [FAILED_RESIDUAL * s * w[key] for key in ("std", "max", "min")]
            else:
                r += [w["std"] * (st["std"] - s), w["max"] * (st[kmax] - mx), w["min"] * (st[kmin] - mn)]
        return np.array(r)

    def evaluate(self, us: list[np.ndarray]) -> list[np.ndarray]:
        """Residual vectors for the sets in `us` (simulated in one parallel batch)."""
        keys = [np.asarray(u, float).tobytes() for u in us]
        todo = [(k, u) for k, u in zip(keys, us) if k not in self.memo]
        todo = list({k: u for k, u in todo}.items())
        if self.count + len(todo) > self.limit:
            raise BudgetExhausted
        cases = [c for _, u in todo for c in self.cases(u)]
        flat = simulate_many(cases, self.pool, steady_stats_or_error)
        n = len(self.table.speed)
        for i, (k, u) in enumerate(todo):
            stats = flat[i * n:(i + 1) * n]
            r = self.residuals(stats)
            self.memo[k] = (r, stats)
            cost = 0.5 * float(r @ r)
            self.history.append(cost)
            failed = [st["error"] for st in stats if "error" in st]
            if failed:
                self.failed.append((self.values(u), failed[0]))
            elif self.best is None or cost < self.best[0]:
                self.best = (cost, np.asarray(u, float).copy(), stats)
        self.count += len(todo)
        return [self.memo[k][0] for k in keys]


# ---------------------------------------------------------------------- search
@dataclass
class FitResult:
    table: StatTable
    settings: FitSettings
    start: dict
    fitted: dict
    cost_start: float
    cost: float
    stats_start: list[dict]
    stats: list[dict]
    stat_extremes: bool
    evaluations: int
    sobol_points: int
    local: list[dict]
    wall_s: float
    at_bounds: list[str]
    history: list[float]
    failed: list = field(default_factory=list)  # (values, why) of the sets that could not run


def _jacobian(ev: Evaluator, u: np.ndarray, r0: np.ndarray) -> np.ndarray:
    h = FD_STEP
    steps = [h if u[i] + h <= 1.0 else -h for i in range(u.size)]
    pts = []
    for i, hi in enumerate(steps):
        p = u.copy()
        p[i] += hi
        pts.append(p)
    cols = ev.evaluate(pts)
    return np.column_stack([(c - r0) / hi for c, hi in zip(cols, steps)])


def _local(ev: Evaluator, u0: np.ndarray, budget: int) -> dict:
    from scipy.optimize import least_squares

    ev.limit = min(ev.s.max_evals, ev.count + budget)
    n0 = ev.count
    info = {"start": ev.values(u0), "cost_start": None, "nfev": 0, "njev": 0}
    calls = {"f": 0, "j": 0}

    def fun(u):
        calls["f"] += 1
        return ev.evaluate([u])[0]

    def jac(u):
        calls["j"] += 1
        return _jacobian(ev, u, ev.evaluate([u])[0])

    try:
        info["cost_start"] = 0.5 * float(np.sum(fun(u0) ** 2))
        res = least_squares(fun, u0, jac=jac, bounds=(0.0, 1.0), method="trf", x_scale=1.0,
                            ftol=1e-6, xtol=1e-5, gtol=1e-8, max_nfev=10 * ev.s.max_evals)
        memo = ev.memo.get(np.asarray(res.x, float).tobytes())
        info.update(status=int(res.status), message=str(res.message), end=ev.values(res.x),
                    cost_end=float(res.cost), end_std=[st["std"] for st in memo[1]] if memo else None)
    except BudgetExhausted:
        info.update(status=None, message="stopped: evaluation budget used up", end=None, cost_end=None,
                    end_std=None)
    info.update(nfev=calls["f"], njev=calls["j"], evaluations=ev.count - n0)
    return info


def fit(table: StatTable, settings: FitSettings, *, progress=None, pool=None) -> FitResult:
    """Fit `settings.params` to `table` (see the module docstring); deterministic. `pool`: where
    the runs go, anything with an executor's map (plant_server.cluster.evaluations, --executor);
    default a local ProcessPoolExecutor of `settings.workers`."""
    from scipy.stats import qmc

    problems = check_settings(settings, table)
    if problems:
        raise ValueError("; ".join(problems))
    wall0 = time.perf_counter()
    say = progress or (lambda msg: None)
    own_pool = pool is None
    if own_pool:
        pool = ProcessPoolExecutor(settings.workers) if settings.workers > 1 else None
    try:
        ev = Evaluator(table, settings, pool)
        u_start = ev.normalise({p.name: p.start for p in settings.params})
        n_sobol = min(settings.starts, max(0, settings.max_evals - 1))
        pts = [u_start]
        if n_sobol:
            sob = qmc.Sobol(d=len(settings.params), scramble=True, seed=settings.seed)
            pts += list(sob.random(n_sobol))
        say(f"global: start point + {n_sobol} Sobol points, {len(table.speed)} speeds each")
        rs = ev.evaluate(pts)
        cost_start = 0.5 * float(rs[0] @ rs[0])
        stats_start = ev.memo[u_start.tobytes()][1]
        order = sorted(range(len(pts)), key=lambda i: (0.5 * float(rs[i] @ rs[i]), i))
        say(f"global: best cost {0.5 * float(rs[order[0]] @ rs[order[0]]):.4g} "
            f"(start {cost_start:.4g}) after {ev.count} sets")
        local = []
        n_local = min(settings.local_starts, len(pts))
        for j in range(n_local):
            left = settings.max_evals - ev.count
            if left < len(settings.params) + 2:
                break
            info = _local(ev, pts[order[j]].copy(), left // (n_local - j))
            local.append(info)
            say(f"local {j + 1}/{n_local}: cost {info['cost_start']} -> {info['cost_end']} "
                f"({info['evaluations']} sets, {info['message']})")
        if ev.best is None:
            raise ValueError(f"no parameter set could be simulated; the first failure: {ev.failed[0][1]} "
                             f"at {ev.failed[0][0]}")
        cost, u_best, stats = ev.best
        fitted = ev.values(u_best)
        return FitResult(table=table, settings=settings, start={p.name: p.start for p in settings.params},
                         fitted=fitted, cost_start=cost_start, cost=cost, stats_start=stats_start, stats=stats,
                         stat_extremes=ev.stat, evaluations=ev.count, sobol_points=n_sobol, local=local,
                         wall_s=time.perf_counter() - wall0, at_bounds=at_bounds(settings.params, fitted),
                         history=list(ev.history), failed=list(ev.failed))
    finally:
        if own_pool and pool is not None:
            pool.shutdown()


def with_params(settings: FitSettings, params) -> FitSettings:
    return replace(settings, params=tuple(params))


def at_bounds(params, fitted: dict) -> list[tuple[str, str, float]]:
    """(name, 'lower'|'upper', bound) of every fitted value within BOUND_TOL of its range
    from a bound."""
    out = []
    for p in params:
        x, tol = fitted[p.name], BOUND_TOL * (p.hi - p.lo)
        if x - p.lo <= tol:
            out.append((p.name, "lower", p.lo))
        elif p.hi - x <= tol:
            out.append((p.name, "upper", p.hi))
    return out


def run_cases(table: StatTable, s: FitSettings, values: dict, speeds=None) -> list[dict]:
    """steady_stats tasks for a parameter set (fitted and fixed values, flat names with the
    catenary. prefix for catenary rules) at the table's speeds (or `speeds`)."""
    merged = {**s.overrides, **values}
    base = dict(model=s.model, catenary=table.catenary,
                catenary_params=run_catenary_params(table, s.model, merged) or None,
                direction=table.direction, preload=table.preload, actuator=s.actuator,
                overrides=split_values(merged)[0], dt=s.dt, substeps=s.substeps,
                spans=s.spans, skip_spans=s.skip_spans, filter_hz=s.filter_hz)
    return [dict(base, speed_kmh=v) for v in (table.speed if speeds is None else speeds)]
