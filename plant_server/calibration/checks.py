"""Checks that a fitted set is a pantograph, not just a curve through a table: what the runs
say about the head (roll, stroke, stops), the eigenmodes of the linear model against the
span-passing band, and a leave-speeds-out check (fit on some speeds, predict the others).

The eigenmode check: a mode whose undamped natural frequency lies inside the band v/L over
the table's speeds is driven at resonance by the span-periodic stiffness. One such mode is
expected: the pantograph-catenary mode (frame and head in phase on the catenary's mean
stiffness, ~1 Hz), which the thesis itself puts there (3.1.2: the std rises in 200-250 km/h
"in the area of the 1st resonance peak"). Any other mode in the band (a head or roll mode
pulled down by the fit) would make the table's shape come from a resonance the pantograph
should not have, and fails the check.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from plant_server.calibration.settings import FitSettings, run_catenary_params, split_values
from plant_server.calibration.stat_table import StatTable

__all__ = ["eigenmodes", "band", "mode_check", "run_checks", "split_speeds", "subtable", "holdout_errors"]

FIRST_MODE = "pantograph-catenary"


def band(table: StatTable, span: float) -> tuple[float, float]:
    """The span-passing band [Hz]: v/L at the table's lowest and highest speed."""
    return table.speed[0] / 3.6 / span, table.speed[-1] / 3.6 / span


def _plant(table: StatTable, s: FitSettings, values: dict, speed_kmh: float):
    from plant_server.plants.lumped import make_plant  # the plant only when a check asks for it

    merged = {**s.overrides, **values}
    return make_plant(model=s.model, catenary=table.catenary,
                      catenary_params=run_catenary_params(table, s.model, merged) or None,
                      direction=table.direction, preload=table.preload, speed_kmh=speed_kmh,
                      actuator=s.actuator, overrides=split_values(merged)[0], dt=s.dt)


def _name(chain, shape: np.ndarray) -> str:
    """What moves in a mode: by the share of kinetic energy per coordinate."""
    names = list(chain.state_names[:chain.n_q])
    inertia = np.zeros(chain.n_q)
    inertia[:chain.n_bodies] = chain.masses
    if chain.i_roll >= 0:
        inertia[chain.i_roll] = chain.j_roll
    if chain.i_cat >= 0:
        inertia[chain.i_cat] = chain.m_c
    energy = inertia * np.abs(shape) ** 2
    energy = energy / energy.sum()
    top = int(np.argmax(energy))
    if top == chain.i_roll:
        return "head roll"
    h = chain.n_bodies - 1
    below = h - 1
    in_phase = below >= 0 and float(np.real(shape[h] * np.conj(shape[below]))) > 0.0
    if top == chain.i_cat:
        return "catenary modal mass"
    if in_phase and energy[below] > 0.2:
        return FIRST_MODE
    return "head on its suspension" if top == h else f"{names[top]} (out of phase with the head)"


def eigenmodes(chain) -> list[dict]:
    """Modes of the linear model (linearize.py: mean catenary stiffness, contact closed, no
    stagger): natural frequency f_n = |lambda| / 2 pi, damping ratio -Re(lambda) / |lambda|,
    what moves; lowest first. An overdamped pair (two real roots) is one entry, zeta >= 1."""
    from plant_server.models.pantograph.linearize import state_matrix

    A, _ = state_matrix(chain)
    lam, vec = np.linalg.eig(A)
    nq = chain.n_q
    out = []
    for i in np.argsort(np.abs(lam)):
        if lam[i].imag < -1e-9:
            continue  # one of each conjugate pair
        w = abs(lam[i])
        if w < 1e-9:
            continue
        out.append({"f_hz": w / (2 * math.pi), "zeta": -lam[i].real / w, "real": abs(lam[i].imag) <= 1e-9,
                    "what": _name(chain, vec[:nq, i])})
    modes, seen = [], set()
    for m in out:  # an overdamped mode gives two real roots of one kind: keep the slower
        key = (m["what"], m["real"])
        if m["real"] and key in seen:
            continue
        seen.add(key)
        modes.append({**m, "zeta": 1.0 if m["real"] and m["zeta"] > 1.0 else m["zeta"]})
    return sorted(modes, key=lambda m: m["f_hz"])


def mode_check(modes: list[dict], lo: float, hi: float) -> list[dict]:
    """Each mode with inside (the band [lo, hi]), accepted and why."""
    first = next((m for m in modes if m["what"] == FIRST_MODE), None)
    out = []
    for m in modes:
        inside = lo <= m["f_hz"] <= hi
        if not inside:
            why, ok = "outside the band", True
        elif m is first:
            why, ok = ("the pantograph-catenary mode: the thesis puts its 1st resonance peak in the band "
                       "(3.1.2, the std rises in 200-250 km/h)"), True
        elif m["zeta"] >= 1.0:
            why, ok = "overdamped: no resonance peak", True
        else:
            why, ok = "a pantograph mode driven at resonance by span passing", False
        out.append({**m, "inside": inside, "ok": ok, "why": why})
    return out


def run_checks(table: StatTable, s: FitSettings, values: dict, stats: list[dict]) -> dict:
    """The plausibility numbers of a fitted set: from its runs (stats, one per table speed)
    and its linear model."""
    plant = _plant(table, s, values, table.speed[0])
    lo, hi = band(table, plant.catenary.span)
    modes = mode_check(eigenmodes(plant.chain), lo, hi)
    return {"band": (lo, hi), "span": plant.catenary.span, "modes": modes,
            "modes_ok": all(m["ok"] for m in modes), "ds": plant.chain.ds,
            "roll_max_deg": max(st["roll_max_deg"] for st in stats),
            "stop_pct": max(st["stop_pct"] for st in stats),
            "stroke_margin": min(st["stroke_margin"] for st in stats),
            "catenary_damping": plant.catenary.damping, "k_mean": plant.catenary.k_mean,
            "presag_m": float(plant.catenary.describe().get("presag_max", plant.catenary.describe().get("presag")))}


# ---------------------------------------------------------------------- leave speeds out
def split_speeds(table: StatTable, fit_speeds=None) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(speeds to fit, speeds held out): the given ones, or every other speed from the first."""
    if fit_speeds is None:
        chosen = table.speed[::2]
    else:
        chosen = tuple(float(v) for v in fit_speeds)
        unknown = [v for v in chosen if v not in table.speed]
        if unknown:
            raise ValueError(f"holdout: {unknown[0]:g} km/h is not a speed of the table "
                             f"({', '.join(f'{v:g}' for v in table.speed)})")
    held = tuple(v for v in table.speed if v not in chosen)
    if not chosen or not held:
        raise ValueError("holdout: the check needs at least one speed to fit and one to hold out")
    return tuple(v for v in table.speed if v in chosen), held


def subtable(table: StatTable, speeds) -> StatTable:
    keep = [i for i, v in enumerate(table.speed) if v in speeds]
    pick = lambda arr: tuple(arr[i] for i in keep)  # noqa: E731
    return replace(table, name=f"{table.name} at {', '.join(f'{v:g}' for v in speeds)} km/h",
                   speed=pick(table.speed), mean=pick(table.mean), std=pick(table.std),
                   max=pick(table.max), min=pick(table.min))


def holdout_errors(table: StatTable, held, stats: list[dict]) -> list[dict]:
    """Per held-out speed: table std, predicted std, error [N], relative error."""
    rows = []
    for v, st in zip(held, stats):
        sd = table.std[table.speed.index(v)]
        rows.append({"speed": v, "std_table": sd, "std_pred": st["std"], "err": st["std"] - sd,
                     "rel": (st["std"] - sd) / sd})
    return rows


def holdout(table: StatTable, s: FitSettings, fit_speeds=None, *, progress=None, pool=None) -> dict:
    """The leave-speeds-out check: the same fit on `fit_speeds` (default every other speed),
    then the set it finds run at the held-out speeds; `pool` as for fit()."""
    from plant_server.calibration.fit import fit, run_cases
    from plant_server.calibration.steady import simulate_many

    chosen, held = split_speeds(table, fit_speeds)
    say = progress or (lambda msg: None)
    say(f"leave-out: fitting on {', '.join(f'{v:g}' for v in chosen)} km/h, "
        f"holding out {', '.join(f'{v:g}' for v in held)} km/h")
    res = fit(subtable(table, chosen), s, progress=lambda m: say(f"leave-out {m}"), pool=pool)
    stats = simulate_many(run_cases(table, s, res.fitted, held), pool)
    return {"fit_speeds": chosen, "held": held, "result": res, "stats": stats,
            "errors": holdout_errors(table, held, stats)}
