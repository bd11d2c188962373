"""Swap latency: from an admin's SWAP request to the step where the new controller answers,
in steps and in wall time, with the plant running at full speed over TCP on one pinned CPU.

    python bench/swap.py [--swaps 20] [--history ROWS]

--history: the rows ACTIVATE carries (run.swap_history; default: the scenario's, the last 2 s).
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plant_server.launch import pin_to_one_cpu  # noqa: E402
from plant_server.commands.swap import request_swap  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--swaps", type=int, default=20)
    ap.add_argument("--history", type=int, default=None, metavar="ROWS")
    args = ap.parse_args()
    pin_to_one_cpu()
    out = Path(tempfile.mkdtemp(prefix="bench-swap-"))
    serve = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(ROOT / "scenarios/ci/passive.toml"),
                              "--endpoint", "tcp://127.0.0.1:0", "--out", str(out), "--no-plots", "--quiet",
                              "--set", "run.duration=600"]
                             + (["--set", f"run.swap_history={args.history}"] if args.history else []),
                             stderr=subprocess.PIPE, text=True)
    ep = serve.stderr.readline().split("listening on ")[1].split()[0]
    procs = [subprocess.Popen([sys.executable, "-m", "controller_client", "pd", "--endpoint", ep, "--standby",
                               "--quiet"]),
             subprocess.Popen([sys.executable, "-m", "controller_client", "passive", "--endpoint", ep, "--quiet"])]
    deadline = time.monotonic() + 120.0  # both controllers connected (a loaded machine takes a while)
    while "pd" not in (out / "events.jsonl").read_text() if (out / "events.jsonl").exists() else True:
        assert time.monotonic() < deadline, "the controllers did not connect within 120 s"
        time.sleep(0.2)
    time.sleep(1.0)
    walls = []
    for i in range(args.swaps):
        t = time.perf_counter()
        r = request_swap(ep, "pd" if i % 2 == 0 else "passive")
        walls.append(time.perf_counter() - t)
        assert r.ok, r.reason
    serve.kill()
    for p in procs:
        p.kill()
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    req = [e for e in events if e["event"] == "swap_requested"]
    eff = [e for e in events if e["event"] == "swap"]
    lag_steps = [e["effective_step"] - r["now"] for r, e in zip(req, eff)]
    took = [e["took_ms"] for e in eff]
    print(f"{len(eff)} swaps at full speed over TCP, one pinned CPU")
    print(f"request -> effect, inside the plant: median {statistics.median(took):.3f} ms, max {max(took):.3f} ms")
    print(f"steps between the plant reading the request and the effective step: median "
          f"{statistics.median(lag_steps)}, max {max(lag_steps)}")
    print(f"admin round trip (connect, handshake, SWAP, SWAP_RESULT): median {statistics.median(walls) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
