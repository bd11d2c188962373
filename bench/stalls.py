"""The largest steps of a run, with their step index: where a run stalls. The quickstart over
TCP (the passive controller as its own process), the serving loop's own step times.

    python bench/stalls.py [--duration 20] [--repeat 1] [--top 6] [--no-pin]
    taskset -c 0 python bench/stalls.py --no-pin   # plant, controller and trace writer on one CPU

Under `taskset -c 0` plant, controller and trace writer share one CPU: a stall of the loop
behind the writer shows as a step k = 999 (mod 1000), the recorder's flush (flush_every 1 s).
Numbers, not assertions: docs/benchmarks.md quotes them.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plant_server.config.scenario import load_scenario  # noqa: E402
from plant_server.launch import build_plant, pin_to_one_cpu  # noqa: E402
from plant_server.plant_run import PlantRun  # noqa: E402
from plant_server.serving.options import ServeOptions  # noqa: E402
from protocol.endpoints import parse_endpoint  # noqa: E402


def step_times(duration: float):
    sc = load_scenario(ROOT / "scenarios" / "quickstart.toml", [f"run.duration={duration}"])
    plant = build_plant(sc)
    opts = ServeOptions(n_steps=sc.n_steps, dt=sc.run.dt)
    with tempfile.TemporaryDirectory() as tmp, PlantRun(plant, parse_endpoint("tcp://127.0.0.1:0"), opts, tmp) as run:
        ctl = subprocess.Popen([sys.executable, "-m", "controller_client", "passive", "--endpoint", run.address,
                                "--quiet"])
        outcome, failed = run.serve()
        run.finish(outcome, str(failed) if failed else None)
        ctl.wait(30)
    if failed is not None:
        raise SystemExit(f"the run failed: {failed}")
    return outcome.step_times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--top", type=int, default=6)
    ap.add_argument("--no-pin", action="store_true", help="leave plant and controller where the OS puts them")
    args = ap.parse_args()
    if not args.no_pin:  # as `plant-server run` does (--pin auto): plant and controller on one CPU
        print(f"pinned to CPU {pin_to_one_cpu()}")
    print(f"load average {os.getloadavg()[0]:.2f}, CPUs {sorted(os.sched_getaffinity(0))}")
    for _ in range(args.repeat):
        t = step_times(args.duration)
        top = sorted(range(len(t)), key=lambda k: -t[k])[:args.top]
        ordered = sorted(t)
        p50, p99 = ordered[len(t) // 2], ordered[int(0.99 * (len(t) - 1))]
        print("largest steps (k: ms):", ", ".join(f"{k}: {t[k] * 1e3:.1f}" for k in top),
              f"| p50 {p50 * 1e6:.0f} µs, p99 {p99 * 1e6:.0f} µs = {p99 / p50:.1f}x p50, "
              f"{sum(x > 0.020 for x in t)} steps over 20 ms")


if __name__ == "__main__":
    main()
