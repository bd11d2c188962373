"""Steady passive runs in-process: the rows the serving loop records for a passive
controller, and their EN 50317 statistics. One run is a picklable task (a dict), so
calibration and validation spread runs over a ProcessPoolExecutor. No sockets.
A case on an 'fe:' catenary runs the FE plant (plants/fe.py, sized to the run as
`plant-server run` sizes it), so lumped and wave model are measured by the same code.
"""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from plant_server.analysis.contact import contact_statistics
from plant_server.plants.lumped import make_plant

__all__ = ["run_distance", "passive_run", "window_stats", "steady_stats", "steady_stats_or_error", "simulate_many",
           "line_geometry", "RUN_MARGIN_M"]

RUN_MARGIN_M = 5.0  # run a little past the last whole span so that it is complete


def run_distance(span: float, spans: int, skip_spans: int) -> float:
    """Track length for `spans` evaluated spans plus `skip_spans` at each end."""
    return (spans + 2 * skip_spans) * span + RUN_MARGIN_M


def passive_run(plant, n_steps: int) -> dict:
    """Rows k = 0..n-1 with the control at 0 (the rows the serving loop records with the
    passive controller, y_k before step k): t, x, contact force, stop force, and the head's
    stroke on its suspension (z_head - z of the body below, deviations from the static
    equilibrium) and roll (0 for a head without roll)."""
    names = [m[0] for m in plant.measurements]
    below = f"z_{plant.chain.body_names[-2]}" if plant.chain.n_bodies > 1 else None
    cols = {"x": "x", "f": "contact_force", "stop": "stop_force", "z_head": "z_head", "roll": "roll"}
    if below:
        cols["z_below"] = below
    idx = {key: names.index(name) for key, name in cols.items() if name in names}
    rows = {key: [0.0] * n_steps for key in idx}
    u = [0.0]
    y = plant.reset()
    step = plant.step
    for k in range(n_steps):
        for key, i in idx.items():
            rows[key][k] = y[i]
        if k + 1 < n_steps:
            y = step(u)
    out = {key: np.asarray(v) for key, v in rows.items()}
    out.setdefault("roll", np.zeros(n_steps))
    out.setdefault("z_below", np.zeros(n_steps))
    out["t"] = plant.t0 + np.arange(n_steps) * plant.dt
    return out


def line_geometry(plant) -> tuple[float, tuple[float, ...]]:
    """(span [m], dropper positions in a span [m]) of a lumped or an FE plant's catenary."""
    if hasattr(plant, "catenary"):
        return float(plant.catenary.span), tuple(getattr(plant.catenary, "droppers", ()))
    return float(plant.model.mesh.span), tuple(float(d) for d in plant.model.p["dropper_positions"])


def _make(case: dict, n_steps: int | None, dt: float):
    """The plant of a case: the FE plant on an 'fe:' catenary (as many spans as the run needs:
    n_steps, or its distance), the lumped one otherwise."""
    if not str(case.get("catenary", "")).startswith("fe:"):
        return make_plant(**case)
    from plant_server.plants.fe import make_fe_plant  # lazy: the FE model's imports

    return make_fe_plant(**case, duration=n_steps * dt if n_steps is not None else None)


def window_stats(plant, run: dict, *, skip_spans: int, filter_hz: float) -> dict:
    """EN 50317 statistics plus how the head used its stroke in the window: stop engagement
    (stop_pct, stop_max [N]), the largest |roll| (roll_max_deg), the largest stroke of a
    suspension unit |z_head +- b roll - z_below| (stroke_max [m]) and what is left of the free
    stroke ds before a stop (stroke_margin [m], negative = on the stop)."""
    span = line_geometry(plant)[0]
    x = run["x"]
    st = contact_statistics(run["t"], x, run["f"], span=span, skip_spans=skip_spans, filter_hz=filter_hz)
    win = st.pop("window")
    lo, hi = win["x_start"], win["x_end"]
    sel = (x >= lo - 1e-9) & (x <= hi + 1e-9) if not win["reduced"] else np.ones(x.size, bool)
    sw = run["stop"][sel]
    roll = run["roll"][sel]
    rel = run["z_head"][sel] - run["z_below"][sel]
    b = plant.chain.b if plant.chain.i_roll >= 0 else 0.0
    stroke = float(np.max(np.maximum(np.abs(rel + b * roll), np.abs(rel - b * roll)))) if rel.size else 0.0
    st.update(spans=win["spans"], reduced=win["reduced"],
              stop_pct=100.0 * float(np.count_nonzero(sw)) / max(1, sw.size),
              stop_max=float(np.max(np.abs(sw))) if sw.size else 0.0,
              roll_max_deg=math.degrees(float(np.max(np.abs(roll)))) if roll.size else 0.0,
              stroke_max=stroke, stroke_margin=float(plant.chain.ds) - stroke)
    return st


def steady_stats(case: dict) -> dict:
    """One steady run (a picklable task): case = make_plant kwargs + spans, skip_spans, filter_hz
    (and optionally distance [m] or n_steps instead of the run length `spans` gives; bands:
    True adds the variance's shares per band, analysis/bands.py).
    Returns the window statistics (mean, std, max, min, stat_max, stat_min, loss_pct, stop_pct,
    roll_max_deg, stroke_max, stroke_margin, ...)."""
    case = dict(case)
    spans, skip, filter_hz = case.pop("spans"), case.pop("skip_spans"), case.pop("filter_hz")
    distance, n = case.pop("distance", None), case.pop("n_steps", None)
    bands = case.pop("bands", False)
    if n is None and distance is not None and str(case.get("catenary", "")).startswith("fe:"):
        n = int(math.ceil(distance / (float(case["speed_kmh"]) / 3.6) / case.get("dt", 1e-3)))
    plant = _make(case, n, case.get("dt", 1e-3))
    v = plant.speed.v
    span, droppers = line_geometry(plant)
    if n is None:
        dist = distance if distance is not None else run_distance(span, spans, skip)
        n = int(math.ceil(dist / v / plant.dt))
    run = passive_run(plant, n)
    out = window_stats(plant, run, skip_spans=skip, filter_hz=filter_hz)
    if bands:  # where the variance lies (analysis/bands.py)
        from plant_server.analysis.bands import band_shares

        x = run["x"]
        lo, hi = skip * span, (math.floor((x[-1] + 1e-9) / span) - skip) * span
        out["bands"] = band_shares(run["t"], run["f"], (x >= lo) & (x < hi), speed_m_s=v, span=span,
                                   droppers=droppers, filter_hz=filter_hz)
    out["speed_kmh"] = v * 3.6
    out["static_force"] = float(plant.chain.f_static)
    out["m_c"] = float(plant.chain.m_c) if plant.chain.modal else None
    return out


def steady_stats_or_error(case: dict) -> dict:
    """steady_stats, or {"error": why} when the run cannot be made (no static equilibrium to
    start from, parameters out of range): a fit meets such sets and must go on."""
    try:
        return steady_stats(case)
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}


def simulate_many(cases: list[dict], pool: ProcessPoolExecutor | None, fn=steady_stats) -> list[dict]:
    """fn (steady_stats) over cases, in order (in parallel when a pool is given)."""
    if pool is None:
        return [fn(c) for c in cases]
    return list(pool.map(fn, cases, chunksize=1))
