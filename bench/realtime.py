"""Real-time pacing: how well `--realtime` holds the wall clock. Runs a scenario (the
quickstart unless --scenario names another, e.g. scenarios/en50318_300.toml: the FE plant)
paced at the given factor over inline and TCP and prints the wall time against the simulated
time, how late the steps started (summary.json's `realtime`) and the plant's step time
(summary.json's `step_time_us`), beside the machine's own floor: a bare Python loop that only
paces itself the same way (Pacer, nothing else), in the same run.

    python bench/realtime.py [--scenario scenarios/quickstart.toml] [--duration 10 | --distance M]
                             [--factor 1] [--transports inline,tcp] [--spin-us 500]

--distance sets run.distance instead of run.duration (for a scenario that gives a distance, as
the EN 50318 ones do); the bare loop then runs the scenario's step count.

Numbers, not assertions: docs/benchmarks.md quotes them.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plant_server.config.scenario import load_scenario  # noqa: E402
from plant_server.launch import run_scenario  # noqa: E402


def bare_loop(n: int, factor: float) -> dict:
    """The floor: the same schedule with no step in it."""
    import time
    from plant_server.serving.pacing import Pacer
    pacer = Pacer(0.001, factor, time.perf_counter, time.sleep)
    for k in range(n):
        pacer.wait(k)
    return {"wall_s": time.perf_counter() - pacer.t0, "realtime": pacer.report()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "quickstart.toml"))
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    ap.add_argument("--distance", type=float, default=None, help="m: run.distance instead of run.duration")
    ap.add_argument("--factor", type=float, default=1.0)
    ap.add_argument("--transports", default="inline,tcp")
    ap.add_argument("--spin-us", type=float, default=None, help="override the spin before each slot")
    args = ap.parse_args()
    if args.spin_us is not None:
        import plant_server.serving.pacing as pacing
        pacing.DEFAULT_SPIN = args.spin_us * 1e-6
        pacing.Pacer.__init__.__defaults__ = (pacing.DEFAULT_SPIN,)
    length = f"run.distance={args.distance}" if args.distance is not None else f"run.duration={args.duration}"
    if args.distance is not None:
        sc = load_scenario(Path(args.scenario), [length])
        args.duration = sc.n_steps * sc.run.dt
    print(f"load average {os.getloadavg()[0]:.2f}; {Path(args.scenario).name}, {args.duration:g} s simulated at "
          f"factor {args.factor:g}")
    print(f"{'transport':>10s} {'wall s':>8s} {'late p50 µs':>12s} {'p99 µs':>8s} {'max µs':>9s} {'overruns':>9s} "
          f"{'step p50 µs':>12s} {'p99 µs':>8s}")
    for kind in ["bare loop"] + args.transports.split(","):
        if kind == "bare loop":
            s = bare_loop(round(args.duration / 0.001), args.factor)
            rt, lat = s["realtime"], s["realtime"]["lateness_us"]
            print(f"{kind:>10s} {s['wall_s']:8.3f} {lat['p50']:12.1f} {lat['p99']:8.1f} {lat['max']:9.1f} "
                  f"{rt['overruns']:9d}")
            continue
        sc = load_scenario(Path(args.scenario),
                           [length, f"run.realtime={args.factor}", "output.plots=false"])
        with tempfile.TemporaryDirectory() as tmp:
            s = run_scenario(sc, out_dir=Path(tmp), transport=kind, plots=False).summary
        rt, lat, st = s["realtime"], s["realtime"]["lateness_us"], s.get("step_time_us") or {}
        print(f"{kind:>10s} {s['wall_s']:8.3f} {lat['p50']:12.1f} {lat['p99']:8.1f} {lat['max']:9.1f} {rt['overruns']:9d} "
              f"{st.get('p50', float('nan')):12.1f} {st.get('p99', float('nan')):8.1f}")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
