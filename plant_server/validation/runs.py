"""Runs behind docs/fe-validation.md and bench/fe_plant.py: in-process, passive (u = 0).

EN 50318 case: 10 spans of 60 m, the pantograph runs x = 0..600 m, skip_spans = 4 leaves
spans 5 and 6 (x = 240..360 m). Its numbers come out of analysis.summary.analyse, the very
function that writes a run's summary.json (20 Hz low-pass over the whole record, then the
window; contact loss on the unfiltered force; the uplift at the support from the plant's
``uplift_support`` measurement, analysis/uplift.py), so `plant-server run
scenarios/en50318_300.toml` gives the same numbers.
"""

from __future__ import annotations

import math
import time

import numpy as np

from plant_server.analysis.contact import contact_statistics
from plant_server.analysis.summary import analyse
from plant_server.models.fe.step import CoupledStepper
from plant_server.plants.fe import make_fe_plant

KMH = 3.6
STAT_KEYS = ("mean", "std", "stat_max", "stat_min", "max", "min", "loss_pct")

__all__ = ["run_passive", "en50318_case", "lumped_std", "fe_std", "STAT_KEYS"]


def run_passive(plant, distance: float, *, supports: bool = False) -> dict:
    """Step ``plant`` with u = 0 over ``distance`` m; arrays t, x, force, uplift_support (the
    FE plant's measurement; absent for a plant without it) and, with ``supports``, the uplift
    at every support at every step; the loop's wall and CPU time (this process's, which other
    work on the machine does not inflate as it does the wall time)."""
    v = plant.speed.velocity(plant.t0)
    n = int(math.ceil(distance / v / plant.dt))
    names = [m for m, _ in plant.measurements]
    cols = {"x": names.index("x"), "force": names.index("contact_force")}
    if "uplift_support" in names:
        cols["uplift_support"] = names.index("uplift_support")
    y = plant.reset()
    rows = np.empty((n + 1, len(y)))
    rows[0] = y
    ups = np.zeros((n + 1, plant.model.mesh.spans + 1)) if supports else None
    step = plant.step
    u = [0.0]
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(1, n + 1):
        rows[k] = step(u)
        if supports:
            ups[k] = plant.support_uplifts()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {"t": plant.t0 + plant.dt * np.arange(n + 1), **{key: rows[:, i].copy() for key, i in cols.items()},
           "wall_s": wall, "cpu_s": cpu, "steps": n}
    if supports:
        out["support_uplift"] = ups
    return out


def en50318_case(speed_kmh: float, catenary_params: dict | None = None, substeps: int = 1,
                 keep_trace: bool = False, compiled: bool | None = None) -> dict:
    """The EN 50318 reference case at ``speed_kmh``: statistics, uplift at the support, cost.
    compiled: True/False forces the compiled step or its numpy/LAPACK twin (models/fe/kernel.py)."""
    t_build = time.perf_counter()
    plant = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", catenary_params=catenary_params,
                          speed_kmh=speed_kmh, actuator="none", substeps=substeps)
    if compiled is not None:
        plant.stepper = CoupledStepper(plant.model, plant.chain, plant.h, plant.model.p["slack_droppers"],
                                       compiled=compiled)
        plant.reset()
    build = time.perf_counter() - t_build
    span, spans = plant.model.mesh.span, plant.model.mesh.spans
    r = run_passive(plant, span * spans, supports=True)
    model = plant.describe()
    meta = {"plant": {"span": span, "droppers": model["catenary"]["droppers"], "speed_kmh": speed_kmh,
                      "model": model}}
    trace = {"t": r["t"], "x": r["x"], "contact_force": r["force"], "uplift_support": r["uplift_support"]}
    res = analyse(trace, meta, {"skip_spans": (spans - 2) // 2, "filter_hz": 20.0})  # the two central spans
    out = {k: float(res["contact_force"][k]) for k in STAT_KEYS}
    cat = res["catenary"]
    out.update(compiled=plant.stepper.kernel.compiled, dofs=int(plant.model.n), uplift_at_support_mm=float(cat["uplift_at_support_mm"]),
               uplift_each_mm=[p["max_mm"] for p in cat["per_support"]],
               uplift_support_x_m=[p["x_m"] for p in cat["per_support"]], window=res["window"],
               en50318=res.get("en50318"), build_s=build, wall_s=r["wall_s"], cpu_s=r["cpu_s"], steps=r["steps"],
               speed_kmh=float(speed_kmh), passes_max=plant.stepper.passes_max,
               unconverged=plant.stepper.unconverged)
    if keep_trace:
        out["trace"] = r
    return out


def lumped_std(model: str, catenary: str, speed_kmh: float, spans: int, skip: int, substeps: int = 4) -> float:
    from plant_server.plants.lumped import make_plant

    plant = make_plant(model=model, catenary=catenary, speed_kmh=speed_kmh, actuator="none", substeps=substeps)
    return passive_force_std(plant, speed_kmh, spans, skip)


def passive_force_std(plant, speed_kmh: float, spans: float, skip: int) -> float:
    """std [N] of a lumped plant's passive contact force over `spans` spans run at speed_kmh,
    `skip` spans left out at each end (EN 50317's window)."""
    span = plant.catenary.span
    n = int(math.ceil(span * spans / (speed_kmh / KMH) / plant.dt))
    names = [m for m, _ in plant.measurements]
    ix, ifc = names.index("x"), names.index("contact_force")
    y = plant.reset()
    xs, fs = [y[ix]], [y[ifc]]
    for _ in range(n):
        y = plant.step([0.0])
        xs.append(y[ix])
        fs.append(y[ifc])
    t = plant.dt * np.arange(n + 1)
    return float(contact_statistics(t, np.asarray(xs), np.asarray(fs), span=span, skip_spans=skip)["std"])


def fe_std(model: str, catenary: str, speed_kmh: float, spans: int, skip: int) -> dict:
    plant = make_fe_plant(model=model, catenary=catenary, catenary_params={"spans": spans},
                          speed_kmh=speed_kmh, actuator="none")
    span = plant.model.mesh.span
    r = run_passive(plant, span * spans)
    st = contact_statistics(r["t"], r["x"], r["force"], span=span, skip_spans=skip)
    return {"std": float(st["std"]), "mean": float(st["mean"]), "loss_pct": float(st["loss_pct"]),
            "wall_s": r["wall_s"], "steps": r["steps"]}
