"""Two source trees, the same job, interleaved: the way to see a change of a few µs per step on
a machine whose speed drifts by tens of percent between runs. Each round runs the quickstart
(passive controller) once per tree, the order alternating; each run is a fresh process with
only its tree on the path (its controller process too), pinned as `plant-server run` pins.

    git worktree add /tmp/before <commit>
    python bench/compare_trees.py /tmp/before [.] [--transport tcp] [--steps 20000] [--repeat 3]

Prints steps/s and p50 / p99 per run, and the median ratio of the pairs. Numbers, not
assertions: docs/benchmarks.md quotes them.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Runs inside the tree under test: only what every tree of this project has had since issue 12.
_JOB = """
import json, sys, tempfile
from pathlib import Path
from plant_server.launch import pin_to_one_cpu, run_scenario
from plant_server.config.scenario import load_scenario
tree, n, kind = sys.argv[1], int(sys.argv[2]), sys.argv[3]
if kind != "inline":
    pin_to_one_cpu()
sc = load_scenario(Path(tree) / "scenarios" / "quickstart.toml",
                   [f"run.duration={n * 0.001}", "controller.name=passive", "output.plots=false"])
with tempfile.TemporaryDirectory() as tmp:
    s = run_scenario(sc, out_dir=Path(tmp), transport=kind, pin=False, plots=False).summary
print(json.dumps({"steps_per_s": s["steps_per_s"], **s["step_time_us"]}))
"""


def run(tree: Path, steps: int, kind: str, job: str = _JOB) -> dict:
    """`job` (a script taking tree, steps, kind) in a fresh process with only `tree` on the path;
    the JSON of its last line. bench/cpu_per_step.py runs its own job through this too."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", job, str(tree), str(steps), kind], env=env, cwd="/",
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path, nargs="?", default=ROOT)
    ap.add_argument("--transport", default="tcp", choices=("tcp", "memory", "inline", "zenoh"))
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    trees = {"before": args.before.resolve(), "after": args.after.resolve()}
    print(f"{args.transport}, {args.steps} steps; before {trees['before']}, after {trees['after']}; "
          f"load average {os.getloadavg()[0]:.2f}")
    ratios = []
    for r in range(args.repeat):
        got = {}
        for name in (("before", "after") if r % 2 == 0 else ("after", "before")):
            got[name] = run(trees[name], args.steps, args.transport)
        for name in ("before", "after"):
            g = got[name]
            print(f"  round {r}  {name:6s} {g['steps_per_s']:9,.0f} steps/s  p50 {g['p50']:6.1f} µs  p99 {g['p99']:6.1f} µs")
        ratios.append(got["after"]["steps_per_s"] / got["before"]["steps_per_s"])
    print(f"after / before steps/s: median {statistics.median(ratios):.2f}x ({', '.join(f'{x:.2f}' for x in ratios)})")


if __name__ == "__main__":
    main()
