"""Lockstep throughput and per-step latency: inline, memory and TCP on the quickstart, next to
a bare TCP ping-pong of the same payload sizes, all in one run on one pinned CPU (inline runs
unpinned, as `plant-server run` runs it: one thread, nothing to keep together).

    python bench/lockstep.py [--steps 20000] [--repeat 3] [--no-pin] [--profile tcp|memory|inline]

Prints a table; docs/benchmarks.md quotes it. Numbers, not assertions: this is not a test.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
ROOT = Path(__file__).resolve().parents[1]

from pingpong import pingpong  # noqa: E402

from plant_server.launch import build_plant, pin_to_one_cpu, run_scenario  # noqa: E402
from plant_server.config.scenario import load_scenario  # noqa: E402
from protocol.codec import encode_control, encode_state  # noqa: E402
from protocol.step_codec import IMPLEMENTATION  # noqa: E402


def pct(values, p):
    s = sorted(values)
    return s[min(len(s) - 1, int(p * (len(s) - 1)))]


def plant_cost(sc, n: int) -> list[float]:
    plant = build_plant(sc)
    u = [0.0] * len(plant.controls)
    plant.reset()
    clock, out = time.perf_counter, []
    for _ in range(n):
        t = clock()
        plant.step(u)
        out.append(clock() - t)
    return out


def profile(sc, kind: str) -> None:
    import cProfile
    import pstats
    with tempfile.TemporaryDirectory() as tmp:
        prof = cProfile.Profile()
        prof.runcall(run_scenario, sc, out_dir=Path(tmp), transport=kind, pin=False, plots=False)
    pstats.Stats(prof).strip_dirs().sort_stats("tottime").print_stats(30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "quickstart.toml"))
    ap.add_argument("--repeat", type=int, default=3, help="rounds of every job, in alternating order")
    ap.add_argument("--no-pin", action="store_true")
    ap.add_argument("--profile", choices=("tcp", "memory", "inline"), help="one run under cProfile, the plant's process")
    args = ap.parse_args()
    every_cpu = os.sched_getaffinity(0)
    cpu = None
    if not args.no_pin:
        cpu = pin_to_one_cpu()
        print(f"pinned to CPU {cpu}")
    dur = args.steps * 0.001
    sc = load_scenario(args.scenario, [f"run.duration={dur}", "controller.name=passive", "output.plots=false"])
    if args.profile:
        profile(sc, args.profile)
        return
    plant = build_plant(sc)
    y0 = plant.reset()
    ping, pong = len(encode_state(0, y0)) + 4, len(encode_control(0, [0.0] * len(plant.controls))) + 4
    jobs = ["plant", "inline", "memory", "tcp", "bare"]
    names = {"plant": "plant.step alone", "bare": f"bare TCP ping-pong ({ping}/{pong} B)"}
    rounds = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeat):
            # This machine's speed drifts by tens of percent over seconds: each round runs every
            # job once, in alternating order, and the figures are medians of per-round ratios.
            row = {}
            for kind in (jobs if r % 2 == 0 else jobs[::-1]):
                if kind == "plant":
                    cost = plant_cost(sc, args.steps)
                    row[kind] = (None, pct(cost, 0.5), pct(cost, 0.99))
                elif kind == "bare":
                    pp = pingpong(args.steps, ping - 4, pong - 4)
                    row[kind] = (1 / statistics.mean(pp), pct(pp, 0.5), pct(pp, 0.99))
                else:
                    os.sched_setaffinity(0, every_cpu if kind == "inline" or cpu is None else {cpu})
                    res = run_scenario(sc, out_dir=Path(tmp) / f"{kind}{r}", transport=kind, pin=False, plots=False)
                    s = res.summary
                    row[kind] = (s["steps_per_s"], s["step_time_us"]["p50"] / 1e6, s["step_time_us"]["p99"] / 1e6)
            rounds.append(row)
    print(f"\n{'':38s} {'steps/s':>10s} {'p50 µs':>8s} {'p99 µs':>8s}   (median of {len(rounds)} rounds)")
    for kind in jobs:
        rate = [r[kind][0] for r in rounds if r[kind][0]]
        p50, p99 = statistics.median(r[kind][1] for r in rounds), statistics.median(r[kind][2] for r in rounds)
        label = names.get(kind, f"lockstep {kind}")
        print(f"{label:38s} {rate and f'{statistics.median(rate):,.0f}' or '-':>10s} {p50 * 1e6:8.1f} {p99 * 1e6:8.1f}")
    med = lambda f: statistics.median(f(r) for r in rounds)  # noqa: E731
    print(f"inline / tcp steps/s: {med(lambda r: r['inline'][0] / r['tcp'][0]):.2f}x; "
          f"tcp p50 / bare p50: {med(lambda r: r['tcp'][1] / r['bare'][1]):.2f}x; "
          f"(bare + plant) p50 / bare p50: {med(lambda r: (r['bare'][1] + r['plant'][1]) / r['bare'][1]):.2f}x")
    print(f"the framework's own cost per step (p50 of tcp - plant - bare): "
          f"{med(lambda r: r['tcp'][1] - r['plant'][1] - r['bare'][1]) * 1e6:.1f} µs; "
          f"inline (p50 of inline - plant): {med(lambda r: r['inline'][1] - r['plant'][1]) * 1e6:.1f} µs")
    print(f"codec: {IMPLEMENTATION}; load average {os.getloadavg()[0]:.2f}")

if __name__ == "__main__":
    main()
