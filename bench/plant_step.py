"""Microseconds per PantographPlant.step (the plant's share of a lockstep round).

    python bench/plant_step.py [--steps N]

Budget: >= 20,000 lockstep steps/s end to end leaves the plant ~20 us per step at
dt = 1 ms, substeps = 1. 'generic' forces the generic chain path (no fast path) to show
what the unrolled two-body path buys.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plant_server.plants.lumped import PantographPlant, make_plant  # noqa: E402

CASES = [  # (label, make_plant kwargs)
    ("en50318-2mass analytic", dict(model="en50318-2mass", catenary="analytic")),
    ("thesis-2mass analytic", dict(model="thesis-2mass", catenary="analytic")),
    ("thesis-2mass SYT 15/15", dict(model="thesis-2mass", catenary="SYT 15/15")),
    ("thesis-3mass analytic", dict(model="thesis-3mass", catenary="analytic")),
    ("dsa380-3mass analytic", dict(model="dsa380-3mass", catenary="analytic")),
]
SUBSTEPS = (1, 2, 8)


def generic_copy(plant: PantographPlant) -> PantographPlant:
    return PantographPlant(params=plant.params, chain=plant.chain, catenary=plant.catenary,
                           catenary_name=plant.catenary_name, speed=plant.speed, direction=plant.direction,
                           dt=plant.dt, substeps=plant.substeps, t0=plant.t0, x0=plant.x0, fast_path=False)


def us_per_step(plant: PantographPlant, steps: int, repeats: int = 3) -> float:
    best = float("inf")
    u = [0.0]
    for _ in range(repeats):
        plant.reset()
        step = plant.step
        t = time.perf_counter()
        for _ in range(steps):
            step(u)
        best = min(best, (time.perf_counter() - t) / steps)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    print(f"us per plant.step, dt = 1 ms, 250 km/h, best of 3 x {args.steps} steps")
    print(f"{'model':26s} {'path':8s}" + "".join(f"{'sub=' + str(s):>10s}" for s in SUBSTEPS))
    for label, kwargs in CASES:
        rows: dict[str, list[float]] = {"fast": [], "generic": []}
        for sub in SUBSTEPS:
            plant = make_plant(speed_kmh=250.0, substeps=sub, **kwargs)
            if plant.fast:
                rows["fast"].append(us_per_step(plant, args.steps))
                plant = generic_copy(plant)
            rows["generic"].append(us_per_step(plant, args.steps))
        for path, values in rows.items():
            if values:
                print(f"{label:26s} {path:8s}" + "".join(f"{v:10.1f}" for v in values))

if __name__ == "__main__":
    main()
