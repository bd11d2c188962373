"""Scenario checks that need the built plant: what the loader alone cannot know."""
from __future__ import annotations

import math

import numpy as np

from plant_server.data import EN50318_FILE

MAX_OMEGA_H = 1.0  # RK4 is stable to ~2.8; below 1 its per-step error stays small


def fastest_mode(plant) -> float:
    """rad/s of the stiffest mode: the linear model's, or the head stop's when engaged (of
    every pantograph of a grouped plant: each group's model)."""
    from plant_server.plants.groups import HasGroups
    if isinstance(plant, HasGroups):
        return max((_fastest(g.model) for g in plant.groups), default=0.0)
    return _fastest(plant.describe())


def _fastest(d: dict) -> float:
    omega = 0.0
    lin = d.get("linear") or {}
    if lin.get("A"):
        omega = float(max(abs(np.linalg.eigvals(np.array(lin["A"], dtype=float)))))
    p = d.get("parameters") or {}
    ks, m1 = p.get("ks"), p.get("m1")
    if ks and m1:
        omega = max(omega, math.sqrt((ks + (p.get("k1") or 0.0)) / m1))
    return omega


def scenario_plant_problems(sc, plant) -> list[str]:
    """What the scenario asks that its built plant cannot do (a step too long for its stiffest
    mode, a speed at the wave speed); the Plant protocol itself, the WELCOME against
    transport.max_frame included, is plants.base.plant_problems (PlantRun asks it)."""
    problems = []
    h = sc.run.dt / sc.run.substeps
    omega = fastest_mode(plant)
    if omega * h > MAX_OMEGA_H:
        need = math.ceil(omega * sc.run.dt / MAX_OMEGA_H)
        problems.append(f"run.dt: {sc.run.dt:g} s with {sc.run.substeps} substeps cannot resolve the stiffest mode "
                        f"({omega / (2 * math.pi):.0f} Hz): use run.substeps >= {need} or a smaller dt")
    wave = wave_speed(sc.plant.catenary)
    top = max([sc.plant.speed or 0.0] + [v for _, v in (sc.plant.speed_profile or ())])
    if wave is not None and top / 3.6 >= wave:
        problems.append(f"plant.speed: {top:g} km/h is at or above the wave speed of {sc.plant.catenary!r} "
                        f"({wave * 3.6:.0f} km/h = sqrt(T/rho) of its contact wire): no lumped or FE "
                        "model of this catenary means anything there")
    return problems


def wave_speed(catenary: str) -> float | None:
    """sqrt(T / rho) of the contact wire, m/s, for a named catenary (None for 'analytic')."""
    name = catenary.removeprefix("fe:")
    if name == "analytic":
        return None
    try:
        from plant_server.models.fe.static import load_catenary_params
        p = load_catenary_params(name)
    except (ValueError, KeyError, ImportError):
        return _en50318_wave_speed(name)
    return math.sqrt(p["contact_tension"] / p["contact_mass"])


def _en50318_wave_speed(name: str) -> float | None:
    if name.lower() not in ("en50318", "en 50318"):
        return None
    import tomllib
    data = tomllib.loads(EN50318_FILE.read_text())["catenary"]
    return math.sqrt(data["contact_tension"] / data["contact_mass"])
