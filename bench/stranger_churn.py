"""What strangers cost a run: the steps/s of `plant-server serve scenarios/ci/passive.toml` with
a passive controller, quiet, then while THREADS threads churn (a rejected handshake each:
connect, SERVER_HELLO, HELLO with an unknown role, REJECT) or churn observers (connect,
WELCOME, close). Both processes are real; the rate is read from the growing trace.csv.

    python bench/stranger_churn.py [--threads 4] [--seconds 2] [--kind reject|observer]

Numbers, not assertions: they depend on the machine and on what else it runs.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from protocol import errors as E  # noqa: E402
from protocol.handshake import client_handshake  # noqa: E402
from protocol.transports import connect  # noqa: E402


def steps(trace: Path) -> int:
    return trace.read_text().count("\n") - 1 if trace.exists() else 0


def rate(trace: Path, seconds: float) -> float:
    n0, t0 = steps(trace), time.monotonic()
    time.sleep(seconds)
    return (steps(trace) - n0) / (time.monotonic() - t0)


def churn_once(ep: str, kind: str) -> None:
    try:
        role = "observer" if kind == "observer" else "nobody"
        ch, _ = client_handshake(connect(ep, 5.0), name="churn", role=role, token=None, timeout=5.0)
        ch.close()
    except E.PantocosimError:
        pass


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=4)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--kind", choices=("reject", "observer"), default="reject")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        plant = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(ROOT / "scenarios/ci/passive.toml"),
                                  "--endpoint", "tcp://127.0.0.1:0", "--out", str(out), "--no-plots", "--quiet",
                                  "--set", "run.duration=600", "--set", "output.flush_every=0.02"],
                                 stderr=subprocess.PIPE, text=True, cwd=ROOT)
        ep = plant.stderr.readline().split("listening on ")[1].split()[0]
        ctl = subprocess.Popen([sys.executable, "-m", "controller_client", "passive", "--endpoint", ep, "--quiet"],
                               cwd=ROOT)
        try:
            while steps(out / "trace.csv") < 500:
                time.sleep(0.05)
            quiet = rate(out / "trace.csv", args.seconds)
            stop = threading.Event()

            def churn():
                while not stop.is_set():
                    churn_once(ep, args.kind)
            ts = [threading.Thread(target=churn, daemon=True) for _ in range(args.threads)]
            for t in ts:
                t.start()
            time.sleep(0.5)
            busy = rate(out / "trace.csv", args.seconds)
            stop.set()
            for t in ts:
                t.join(10)
        finally:
            plant.kill(), ctl.kill()
            plant.wait(), ctl.wait()
    print(f"{args.kind} churn, {args.threads} threads: quiet {quiet:,.0f} steps/s, busy {busy:,.0f} steps/s "
          f"({busy / quiet:.2f} of quiet)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
