"""Cost of the finite-element catenary plant: the EN 50318 case at 300 km/h (10 spans of
60 m, x = 0..600 m, 7200 steps of 1 ms), in process, passive.

    python bench/fe_plant.py [--speed 300] [--substeps 1] [--repeat 1] [--kernel both|compiled|python]

Prints, per FE kernel (models/fe/kernel.py: the compiled one, or the numpy/LAPACK twin that
PANTOCOSIM_PURE_PYTHON=1 forces), the model build, microseconds per step (wall and CPU), the
real-time factor (dt over the wall time of a step: 4x means a step takes a quarter of dt),
and the EN 50318 quantities. With --kernel both the two run as separate processes in ABBA
order (this machine's speed drifts between seconds), and the quantities' largest relative
difference between the two is printed.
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
QUANTITIES = ("mean", "std", "max", "min", "uplift_at_support_mm")


def one(speed: float, substeps: int) -> dict:
    sys.path.insert(0, str(ROOT))
    from plant_server.models.fe.kernel import IMPLEMENTATION
    from plant_server.validation.runs import en50318_case

    t0 = time.perf_counter()
    r = en50318_case(speed, substeps=substeps)
    r = {k: v for k, v in r.items() if isinstance(v, (int, float, str))}
    r.update(total_s=time.perf_counter() - t0, kernel=IMPLEMENTATION)
    return r


def run_child(kernel: str, speed: float, substeps: int) -> dict:
    env = dict(os.environ)
    env.pop("PANTOCOSIM_PURE_PYTHON", None)
    if kernel == "python":
        env["PANTOCOSIM_PURE_PYTHON"] = "1"
    out = subprocess.run([sys.executable, __file__, "--one", "--speed", str(speed), "--substeps", str(substeps)],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed", type=float, default=300.0, help="km/h (default 300)")
    ap.add_argument("--substeps", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1, help="runs per kernel; the medians are reported")
    ap.add_argument("--kernel", choices=("both", "compiled", "python"), default="both")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(one(a.speed, a.substeps)))
        return 0
    kernels = ("compiled", "python") if a.kernel == "both" else (a.kernel,)
    order = []
    for i in range(a.repeat):
        order += list(kernels if i % 2 == 0 else reversed(kernels))
    results = {k: [] for k in kernels}
    for k in order:
        results[k].append(run_child(k, a.speed, a.substeps))
    print(f"EN 50318, {a.speed:g} km/h, 10 spans, dt 1 ms, substeps {a.substeps}, load {os.getloadavg()[0]:.1f}")
    med = {}
    for k, rs in results.items():
        rs = sorted(rs, key=lambda r: r["wall_s"])
        r = rs[len(rs) // 2]
        med[k] = r
        us = r["wall_s"] / r["steps"] * 1e6
        cpu = r["cpu_s"] / r["steps"] * 1e6
        dt_us = 1e3  # one plant step is dt = 1 ms
        print(f"  {k:8s} (ran: {r['kernel']}) build {r['build_s']:5.2f} s  {us:6.0f} us/step (CPU {cpu:4.0f})  "
              f"real time x{dt_us / us:4.2f}   mean {r['mean']:.2f} N  std {r['std']:.2f} N  max {r['max']:.1f}  "
              f"min {r['min']:.1f}  uplift {r['uplift_at_support_mm']:.2f} mm")
    if len(med) == 2:
        c, p = med["compiled"], med["python"]
        worst = max(abs(c[q] - p[q]) / max(abs(p[q]), 1e-12) for q in QUANTITIES)
        print(f"  largest relative difference of the EN 50318 quantities, compiled vs python: {worst:.2e}")
        print(f"  speed-up per step (wall): {p['wall_s'] / c['wall_s']:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
