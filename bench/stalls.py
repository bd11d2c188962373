"""The largest steps of a run, with their step index: where a run stalls. The quickstart over
TCP (the passive controller as its own process), the serving loop's own step times.

    taskset -c 0 python bench/stalls.py [--duration 20] [--repeat 1] [--top 6]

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
from plant_server.launch import build_plant  # noqa: E402
from plant_server.run import PlantRun  # noqa: E402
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
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}, CPUs {sorted(os.sched_getaffinity(0))}")
    for _ in range(args.repeat):
        t = step_times(args.duration)
        top = sorted(range(len(t)), key=lambda k: -t[k])[:args.top]
        p50 = sorted(t)[len(t) // 2]
        print("largest steps (k: ms):", ", ".join(f"{k}: {t[k] * 1e3:.1f}" for k in top), f"| p50 {p50 * 1e6:.0f} µs")


if __name__ == "__main__":
    main()
