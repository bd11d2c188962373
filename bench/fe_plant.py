"""Cost of the finite-element catenary plant: the EN 50318 case at 300 km/h (10 spans of
60 m, x = 0..600 m, 7200 steps of 1 ms), in process, passive. Prints seconds.

    python bench/fe_plant.py [--speed 300] [--substeps 1] [--repeat 1]

Budget (issue 8): under 60 s on this machine. Reported: model build (mesh, design state,
static stiffness table, factorisations), the run's wall time, and microseconds per step.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plant_server.models.fe.model import _cached  # noqa: E402
from plant_server.validation.runs import en50318_case  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed", type=float, default=300.0, help="km/h (default 300)")
    ap.add_argument("--substeps", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1, help="runs; the best is reported")
    a = ap.parse_args(argv)
    best = None
    for _ in range(a.repeat):
        _cached.cache_clear()  # build from nothing each time
        t0 = time.perf_counter()
        r = en50318_case(a.speed, substeps=a.substeps)
        total = time.perf_counter() - t0
        if best is None or total < best[0]:
            best = (total, r)
    total, r = best
    print(f"EN 50318, {a.speed:g} km/h, 10 spans, {r['steps']} steps of 1 ms, substeps {a.substeps}")
    print(f"  build  {r['build_s']:.2f} s   run  {r['wall_s']:.2f} s   "
          f"({r['wall_s'] / r['steps'] * 1e6:.0f} us/step; CPU {r['cpu_s'] / r['steps'] * 1e6:.0f} us/step)   "
          f"total  {total:.2f} s")
    print(f"  contact force: mean {r['mean']:.1f} N, std {r['std']:.1f} N, uplift at the support "
          f"{r['uplift_at_support_mm']:.1f} mm  (budget: total < 60 s: "
          f"{'ok' if total < 60.0 else 'OVER'})")
    return 0 if total < 60.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
