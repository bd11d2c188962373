"""plant.step's own time inside a run, beside the same call alone: what sharing a CPU with a
second Python process (the controller over TCP) costs code that did not change. The
quickstart's plant, each call timed with perf_counter; alone, inline and TCP alternate.

    python bench/plant_in_situ.py [--steps 20000] [--repeat 2]

Numbers, not assertions: docs/benchmarks.md quotes them.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import plant_server.launch as launch  # noqa: E402
from plant_server.config.scenario import load_scenario  # noqa: E402


def timed_builder(times: list):
    """launch.build_plant, with every plant.step of the plant it builds timed into `times`."""
    build = launch.build_plant

    def builder(sc):
        plant = build(sc)
        step, clock = plant.step, time.perf_counter

        def timed(u):
            t = clock()
            y = step(u)
            times.append(clock() - t)
            return y
        plant.step = timed
        return plant
    return builder


def alone(sc, n: int) -> float:
    plant = launch.build_plant(sc)
    plant.reset()
    u, clock, out = [0.0] * len(plant.controls), time.perf_counter, []
    for _ in range(n):
        t = clock()
        plant.step(u)
        out.append(clock() - t)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    print(f"pinned to CPU {launch.pin_to_one_cpu()}")
    sc = load_scenario(ROOT / "scenarios" / "quickstart.toml",
                       [f"run.duration={args.steps * 0.001}", "controller.name=passive", "output.plots=false"])
    print(f"{'':8s} {'plant.step p50 µs':>18s} {'step p50 µs':>12s}")
    original = launch.build_plant
    for _ in range(args.repeat):
        print(f"{'alone':8s} {alone(sc, args.steps) * 1e6:18.1f} {'-':>12s}")
        for kind in ("inline", "tcp"):
            times: list[float] = []
            launch.build_plant = timed_builder(times)
            try:
                with tempfile.TemporaryDirectory() as tmp:
                    s = launch.run_scenario(sc, out_dir=Path(tmp), transport=kind, pin=False, plots=False).summary
            finally:
                launch.build_plant = original
            print(f"{kind:8s} {statistics.median(times) * 1e6:18.1f} {s['step_time_us']['p50']:12.1f}")


if __name__ == "__main__":
    main()
