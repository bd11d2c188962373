"""Per-step cost of the raw-doubles transport (raw+tcp://, Simulink's blocks) against TCP with
msgpack, on the same scenario and the same PD law, both peers pinned to one CPU.

    python bench/raw_lockstep.py [--steps 20000] [--no-pin]

raw: the plant (run_scenario, transport raw) with examples/simulink_like_client.py as its
peer; tcp: the same scenario with the shipped `pd` as a controller-client process. Prints
steps/s and the p50/p99 of the plant's step time (summary.json step_time_us). Numbers, not
assertions: this is not a test.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plant_server.config.scenario import load_scenario  # noqa: E402
from plant_server.launch import build_plant, pin_to_one_cpu, run_scenario  # noqa: E402


def wire_indices(sc) -> tuple[int, int, int]:
    names = [m[0] for m in build_plant(sc).measurements]
    return len(names), names.index("z_head"), names.index("vz_frame")


def run(sc, kind: str, out: Path) -> dict:
    if kind == "tcp":
        return run_scenario(sc, out_dir=out, transport="tcp", pin=False, plots=False).summary
    n_y, head, frame = wire_indices(sc)
    box: dict = {}
    t = threading.Thread(target=lambda: box.update(res=run_scenario(sc, out_dir=out, transport="raw", pin=False,
                                                                    plots=False)))
    t.start()
    import time
    endpoint = None
    for _ in range(600):  # the listener's port: the events file names it
        try:
            for line in (out / "events.jsonl").read_text().splitlines():
                if '"listening"' in line:
                    endpoint = line.split('"address": "')[1].split('"')[0]
        except (FileNotFoundError, IndexError):
            pass
        if endpoint:
            break
        time.sleep(0.05)
    sim = subprocess.Popen([sys.executable, str(ROOT / "examples" / "simulink_like_client.py"), "--endpoint",
                            endpoint, "--n-y", str(n_y), "--head", str(head), "--frame", str(frame)],
                           stderr=subprocess.DEVNULL)
    t.join()
    sim.wait(30)
    return box["res"].summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--no-pin", action="store_true")
    args = ap.parse_args()
    if not args.no_pin:
        print(f"pinned to CPU {pin_to_one_cpu()} (both peers)")
    sc = load_scenario(ROOT / "scenarios" / "pd.toml", [f"run.duration={args.steps * 0.001}", "output.plots=false"])
    print(f"{'transport':<10} {'steps/s':>9} {'p50 µs':>8} {'p99 µs':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for i, kind in enumerate(("tcp", "raw", "tcp", "raw")):
            s = run(sc, kind, Path(tmp) / f"{kind}-{i}")
            st = s.get("step_time_us") or {}
            if not s.get("steps_per_s"):
                print(f"{kind}: failed: {s.get('error')}")
                continue
            print(f"{kind:<10} {s['steps_per_s']:>9,.0f} {st.get('p50', 0):>8.1f} {st.get('p99', 0):>8.1f}")


if __name__ == "__main__":
    main()
