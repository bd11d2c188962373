"""What a shadow costs the active loop: the quickstart over TCP with no shadow, then with one
passive shadow ([[standby]] shadow = true), several rounds interleaved, one pinned CPU for the
plant (controllers elsewhere when there is another CPU).

    python bench/shadow_cost.py [--steps 20000] [--rounds 3]

Numbers, not assertions. docs/benchmarks.md quotes them.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plant_server.config.scenario import load_scenario  # noqa: E402
from plant_server.launch import pin_to_one_cpu, run_scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    pin_to_one_cpu()
    sets = [f"run.duration={args.steps * 0.001}", "controller.name=passive", "output.plots=false"]
    cases = {"no shadow": [], "one passive shadow": ['standby=[{name = "s", controller = "passive", shadow = true}]']}
    rates: dict[str, list[float]] = {name: [] for name in cases}
    p50: dict[str, list[float]] = {name: [] for name in cases}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for name, extra in cases.items():
                sc = load_scenario(ROOT / "scenarios" / "quickstart.toml", sets + extra)
                s = run_scenario(sc, out_dir=Path(tmp) / f"{r}-{len(extra)}", transport="tcp", pin=False,
                                 plots=False).summary
                rates[name].append(s["steps_per_s"])
                p50[name].append(s["step_time_us"]["p50"])
    print(f"{'':24s} {'steps/s (median)':>17s} {'p50 µs (median)':>16s}")
    for name in cases:
        print(f"{name:24s} {statistics.median(rates[name]):17,.0f} {statistics.median(p50[name]):16.1f}")


if __name__ == "__main__":
    main()
