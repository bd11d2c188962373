"""Cost of the finite-element catenary plant: the EN 50318 case at 300 km/h (10 spans of
60 m, x = 0..600 m, 7200 steps of 1 ms), in process, passive.

    python bench/fe_plant.py [--speed 300] [--substeps 1] [--repeat 1]
                             [--kernel all|both|compiled|python|direct]
    python bench/fe_plant.py --pantographs 2 [--speed 300] [--repeat 1]

Prints, per step implementation, the model build, microseconds per step (wall and CPU), the
real-time factor (dt over the wall time of a step: 4x means a step takes a quarter of dt),
the EN 50318 quantities and how many are inside the standard's ranges. compiled: the default
plant (the compiled step, models/fe/_fekernel.c + _fesmall.c, on the default 0.5 m mesh);
python: its numpy/LAPACK twin on the same mesh (PANTOCOSIM_PURE_PYTHON=1); direct: the twin on
the 0.25 m mesh the plant had before #26 (the direct integration docs/fe-validation.md compares
the fast plant with). Each runs as a separate process, in ABBA order (this machine's speed
drifts between seconds); the quantities' largest relative difference of compiled against the
others is printed. all = the three, both = compiled and python.

--pantographs 2: scenarios/double/syt15-300-200m.toml's plant (SYT 15/15, two thesis-2mass
pantographs 200 m apart, 785 m run, 9420 steps), passive, in process, against the plant of the
leading pantograph alone on the same mesh, in ABBA order: microseconds per step, wall and CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
QUANTITIES = ("mean", "std", "stat_max", "stat_min", "max", "min", "uplift_at_support_mm")


DIRECT_ELEMENT = 0.25  # m: the mesh before #26 (validation/fe_fast.py REFERENCE_ELEMENT)


def one(speed: float, substeps: int, element: float | None) -> dict:
    sys.path.insert(0, str(ROOT))
    from plant_server.models.fe.kernel import IMPLEMENTATION
    from plant_server.validation.runs import en50318_case

    t0 = time.perf_counter()
    r = en50318_case(speed, {"element_size": element} if element else None, substeps=substeps)
    en = r.get("en50318") or {}
    r = {k: v for k, v in r.items() if isinstance(v, (int, float, str))}
    r.update(total_s=time.perf_counter() - t0, kernel=IMPLEMENTATION, inside=en.get("inside"), of=en.get("of"))
    return r


def double(pantographs: int, speed: float) -> dict:
    """The double scenario's plant (or its leading pantograph alone on the same mesh), stepped
    passive over the run: wall and CPU seconds, steps."""
    sys.path.insert(0, str(ROOT))
    from plant_server.config.scenario import load_scenario
    from plant_server.launch import build_plant

    sc = load_scenario(ROOT / "scenarios" / "double" / "syt15-300-200m.toml", [f"plant.speed={speed}"])
    plant = build_plant(sc)
    if pantographs == 1:
        from plant_server.plants.fe import make_fe_plant
        p = sc.plant
        plant = make_fe_plant(model=p.model, catenary=p.catenary, catenary_params={"spans": plant.model.mesh.spans},
                              direction=p.direction, preload=p.preload, speed_kmh=p.speed, actuator=p.actuator,
                              dt=sc.run.dt, x0=sc.run.x0)
    zero = [0.0] * len(plant.controls)
    plant.reset()
    w, c = time.perf_counter(), time.process_time()
    for _ in range(sc.n_steps):
        plant.step(zero)
    return {"wall_s": time.perf_counter() - w, "cpu_s": time.process_time() - c, "steps": sc.n_steps,
            "dofs": int(plant.model.n)}


def run_child(kernel: str, speed: float, substeps: int) -> dict:
    env = dict(os.environ)
    env.pop("PANTOCOSIM_PURE_PYTHON", None)
    if kernel in ("python", "direct"):
        env["PANTOCOSIM_PURE_PYTHON"] = "1"
    extra = ["--element", str(DIRECT_ELEMENT)] if kernel == "direct" else []
    out = subprocess.run([sys.executable, __file__, "--one", "--speed", str(speed), "--substeps", str(substeps),
                          *extra], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed", type=float, default=300.0, help="km/h (default 300)")
    ap.add_argument("--substeps", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1, help="runs per kernel; the medians are reported")
    ap.add_argument("--kernel", choices=("all", "both", "compiled", "python", "direct"), default="all")
    ap.add_argument("--pantographs", type=int, choices=(1, 2), default=1,
                    help="2: the double scenario (scenarios/double/syt15-300-200m.toml) against one pantograph")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--element", type=float, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(one(a.speed, a.substeps, a.element)))
        return 0
    if a.pantographs == 2:
        return main_double(a.speed, a.repeat)
    kernels = {"all": ("compiled", "python", "direct"), "both": ("compiled", "python")}.get(a.kernel, (a.kernel,))
    order = []
    for i in range(a.repeat):
        order += list(kernels if i % 2 == 0 else reversed(kernels))
    results = {k: [] for k in kernels}
    for k in order:
        results[k].append(run_child(k, a.speed, a.substeps))
    print(f"EN 50318, {a.speed:g} km/h, 10 spans, dt 1 ms, substeps {a.substeps}, load {os.getloadavg()[0]:.1f} "
          "(wall: median of the runs; CPU: this process's)")
    med = {}
    for k, rs in results.items():
        rs = sorted(rs, key=lambda r: r["wall_s"])
        r = rs[len(rs) // 2]
        med[k] = r
        us = r["wall_s"] / r["steps"] * 1e6
        cpu = r["cpu_s"] / r["steps"] * 1e6
        dt_us = 1e3  # one plant step is dt = 1 ms
        print(f"  {k:8s} ({r['kernel']:8s} {r['dofs']:5d} dofs) build {r['build_s']:5.2f} s  {us:6.0f} us/step "
              f"(CPU {cpu:4.0f})  real time x{dt_us / us:4.2f} (CPU x{dt_us / cpu:4.2f})   mean {r['mean']:.2f} N  "
              f"std {r['std']:.2f} N  max {r['max']:.1f}  min {r['min']:.1f}  uplift {r['uplift_at_support_mm']:.2f} mm  "
              f"EN 50318 {r['inside']}/{r['of']} inside")
    c = med.get("compiled")
    for other in ("python", "direct"):
        if c is None or other not in med:
            continue
        p = med[other]
        worst = max(abs(c[q] - p[q]) / max(abs(p[q]), 1e-12) for q in QUANTITIES)
        print(f"  largest relative difference of the EN 50318 quantities, compiled vs {other}: {worst:.2e}; "
              f"speed-up per step: {p['wall_s'] / c['wall_s']:.2f}x wall, {p['cpu_s'] / c['cpu_s']:.2f}x CPU")
    return 0


def main_double(speed: float, repeat: int) -> int:
    runs = {1: [], 2: []}
    for i in range(repeat):
        for n in ((1, 2) if i % 2 == 0 else (2, 1)):
            runs[n].append(double(n, speed))
    print(f"SYT 15/15, {speed:g} km/h, pantographs 200 m apart, dt 1 ms, load {os.getloadavg()[0]:.1f} "
          "(median of the runs)")
    for n, rs in runs.items():
        r = sorted(rs, key=lambda r: r["wall_s"])[len(rs) // 2]
        print(f"  {n} pantograph{'s' if n > 1 else ' '} ({r['dofs']} dofs, {r['steps']} steps): "
              f"{r['wall_s'] / r['steps'] * 1e6:6.0f} us/step wall (CPU {r['cpu_s'] / r['steps'] * 1e6:4.0f}), "
              f"the run {r['wall_s']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
