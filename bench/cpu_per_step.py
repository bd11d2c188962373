"""CPU time per lockstep step, plant and controller together. Pinned to one CPU in lockstep,
the plant waits while the controller works and the other way round, so a quiet machine's
step takes about the CPU time of both processes' threads; on a machine shared with other
work the wall clock stretches by the load, the CPU time less (caches and switches still
stretch it: at load 45 TCP's figure spread 129-313 µs, docs/zenoh.md). Each row is the slope between a short and a long run in fresh processes
(start-up, gain design and the report cancel out), interleaved, for every tree and transport.

    python bench/cpu_per_step.py [--transport tcp --transport zenoh] [--tree DIR ...]
                                 [--steps 2000 12000] [--repeat 3]

Prints µs of CPU per step (user + system, the plant process and its children: the
controller and the trace writer), and the ratio to the first transport's, i.e. the
steps/s a quiet machine would give relative to it. Numbers, not assertions.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_trees import run as run_in_tree  # noqa: E402  (one way to run a job in a tree)

# Runs inside the tree under test (what every tree since issue 12 has), like compare_trees.py.
_JOB = """
import json, resource, sys, tempfile
from pathlib import Path
from plant_server.launch import pin_to_one_cpu, run_scenario
from plant_server.config.scenario import load_scenario
tree, n, kind = sys.argv[1], int(sys.argv[2]), sys.argv[3]
pin_to_one_cpu()
sc = load_scenario(Path(tree) / "scenarios" / "quickstart.toml",
                   [f"run.duration={n * 0.001}", "controller.name=passive", "output.plots=false"])
with tempfile.TemporaryDirectory() as tmp:
    s = run_scenario(sc, out_dir=Path(tmp), transport=kind, pin=False, plots=False).summary
cpu = sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                            resource.getrusage(resource.RUSAGE_CHILDREN)))
print(json.dumps({"cpu_s": cpu, "steps": s.get("steps"), "steps_per_s": s["steps_per_s"]}))
"""


def run(tree: Path, steps: int, kind: str) -> dict:
    return run_in_tree(tree, steps, kind, job=_JOB)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--transport", action="append", choices=("tcp", "memory", "zenoh"))
    ap.add_argument("--tree", action="append", type=Path)
    ap.add_argument("--steps", type=int, nargs=2, default=(2000, 12000))
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    kinds = a.transport or ["tcp", "zenoh"]
    trees = [t.resolve() for t in (a.tree or [ROOT])]
    short, long_ = a.steps
    print(f"{', '.join(kinds)}; trees {', '.join(map(str, trees))}; {short} and {long_} steps, "
          f"{a.repeat} rounds; load average {os.getloadavg()[0]:.1f}")
    rows = [(t, k) for t in trees for k in kinds]
    got: dict = {row: [] for row in rows}
    for r in range(a.repeat):
        for row in (rows if r % 2 == 0 else rows[::-1]):
            lo, hi = run(row[0], short, row[1]), run(row[0], long_, row[1])
            got[row].append((hi["cpu_s"] - lo["cpu_s"]) / (long_ - short) * 1e6)
    for t in trees:
        base = statistics.median(got[(t, kinds[0])])
        for k in kinds:
            us = got[(t, k)]
            med = statistics.median(us)
            print(f"  {t.name:16s} {k:6s} {med:7.1f} µs CPU per step  ({', '.join(f'{x:.1f}' for x in us)})"
                  f"  {kinds[0]}/{k}: {base / med:.2f}")


if __name__ == "__main__":
    main()
