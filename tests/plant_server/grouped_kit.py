"""A grouped run's results folder (two pantographs, `lead.*` and `trail.*` columns), written
through the project's own recorder and trace-writer process (results/recorder.py), so that
what the analysis, plots, report and study read is what a grouped plant's run writes.

The signals are made up, chosen so that each statistic has a value the tests compute
themselves from the columns: both pantographs run at 50 m/s on 50 m spans, the trailing one
100 m behind (x from -100 m); the trailing one bounces off the wire (contact loss), the
leading one does not; the trailing one's controller is swapped half way.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from plant_server.results.recorder import Recorder

DT, N, SPEED, SPAN, SPACING = 0.002, 6000, 50.0, 50.0, 100.0
SWAP_K = 3000
GROUPS = ("lead", "trail")
NAMES = (("x", "m"), ("v", "m/s"), ("contact_force", "N"), ("z_head", "m"), ("z_frame", "m"),
         ("control_force", "N"), ("uplift_support", "m"))


def signals(group: str) -> dict[str, np.ndarray]:
    """One pantograph's measurement columns and its control, by single-pantograph name."""
    k = np.arange(N)
    t = k * DT
    x = SPEED * t - (SPACING if group == "trail" else 0.0)
    wave = np.sin(2 * np.pi * x / SPAN)
    if group == "lead":
        force = 120.0 + 20.0 * wave + 5.0 * np.sin(2 * np.pi * 3.0 * t)
        head = 0.03 * wave
    else:  # rides the leading one's waves: large oscillation, off the wire at its troughs
        force = np.maximum(0.0, 110.0 + 90.0 * wave + 40.0 * np.sin(2 * np.pi * x / 8.0))
        head = 0.06 * wave + 0.01 * np.sin(2 * np.pi * x / 8.0)
    u = (5.0 if group == "lead" else 0.0) * np.cos(2 * np.pi * t)
    if group == "trail":
        u[SWAP_K:] = -8.0 * np.cos(2 * np.pi * t[SWAP_K:])
    uplift = np.abs(head) * (0.8 if group == "lead" else 1.1)
    return {"x": x, "v": np.full(N, SPEED), "contact_force": force, "z_head": head, "z_frame": 0.5 * head,
            "control_force": u, "uplift_support": uplift, "u_force": u}


def shadow_request(k: int) -> list[float]:
    """What the shadow asks at step k, both pantographs' controls."""
    return [1.0 + 0.001 * k, -2.0 + 0.002 * k]


def controller_at(k: int) -> str:
    return "lead=pd;trail=passive" if k < SWAP_K else "lead=pd;trail=lqr"


def write_grouped_run(out: Path, *, model: dict | None = None, speed_kmh: float = 180.0, shadow: bool = False) -> Path:
    """The results folder of a two-pantograph run in `out` (trace.csv, run.json, events.jsonl;
    with `shadow`, shadow.csv of a shadow asking both pantographs for shadow_request(k))."""
    measurements = [(f"{g}.{n}", u) for g in GROUPS for n, u in NAMES]
    controls = [(f"{g}.force", "N", -500.0, 500.0) for g in GROUPS]
    cols = {g: signals(g) for g in GROUPS}
    plant = {"span": SPAN, "droppers": [5.0, 15.0, 25.0, 35.0, 45.0], "speed_kmh": speed_kmh,
             "groups": list(GROUPS), "model": model or {"model": "made-up two-pantograph plant"}}
    meta = {"dt": DT, "plant": plant, "analysis": {"skip_spans": 2, "filter_hz": 20.0}}
    rec = Recorder(out, measurements=measurements, controls=controls, dt=DT, run_meta=meta, recording=False)
    current = None
    for k in range(N):
        if controller_at(k) != current:
            current = controller_at(k)
            rec.active_controller(current)
        y = [cols[g][n][k] for g in GROUPS for n, _ in NAMES]
        rec.step(k, y, [cols[g]["u_force"][k] for g in GROUPS])
        if shadow:
            rec.shadow(k, "shadow-lqr", shadow_request(k))
    rec.close()
    assert rec.write_error is None, rec.write_error
    (Path(out) / "summary.json").write_text(json.dumps({"complete": True, "steps": N}))
    return Path(out)


def window(group: str) -> tuple[float, float]:
    """The EN 50317 window (skip 2 whole spans at each end), worked out by hand: the leading
    pantograph covers 0 .. 599.9 m (whole spans 0 .. 550 m), the trailing one -100 .. 499.9 m
    (whole spans -100 .. 450 m)."""
    return (100.0, 450.0) if group == "lead" else (0.0, 350.0)
