"""The peers job: a mass-spring plant served by the library API (plant_server.api.serve_plant)
to a PD controller in another process (controller_client.client.run_controller) over TCP,
beside the same job written by hand (TCP, the same framing and msgpack payloads, the same
plant and PD, no framework), in one run, both pinned to one CPU.

    python bench/peers_job.py [--steps 20000] [--repeat 6] [--no-pin] [--profile plant|controller]

`--profile plant` runs the library job once under cProfile (the plant's process) and prints
where its time goes; `--profile controller` does the same for the controller's process.
Numbers, not assertions: docs/benchmarks.md quotes them.
"""
from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import msgpack  # noqa: E402
from mass_spring import MassSpring, PDController  # noqa: E402
from protocol.step_codec import IMPLEMENTATION  # noqa: E402

HDR = struct.Struct(">I")


# --- the job written by hand --------------------------------------------------------------

def _recv_frame(sock, buf: bytearray) -> bytes:
    while True:
        if len(buf) >= 4:
            (n,) = HDR.unpack_from(buf)
            if len(buf) >= 4 + n:
                payload = bytes(buf[4:4 + n])
                del buf[:4 + n]
                return payload
        chunk = sock.recv(65536)
        if not chunk:
            raise EOFError
        buf += chunk


def bare_controller(port: int) -> None:
    """The child of the hand-written job: unpack STATE, PD, pack CONTROL, until EOF."""
    sock = socket.create_connection(("127.0.0.1", port))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    kp, kd = PDController().kp, PDController().kd
    buf = bytearray()
    cpu0 = time.process_time()
    try:
        while True:
            _, k, x, v = msgpack.unpackb(_recv_frame(sock, buf))
            payload = msgpack.packb([6, k, -kp * x - kd * v])
            sock.sendall(HDR.pack(len(payload)) + payload)
    except EOFError:
        pass
    print(time.process_time() - cpu0, flush=True)  # the parent reads this process's CPU time


def bare_job(n: int) -> tuple[list[float], dict]:
    """Seconds per step of the hand-written job (round trip + plant.step), and the CPU
    seconds of each side."""
    lst = socket.socket()
    lst.bind(("127.0.0.1", 0))
    lst.listen(1)
    child = subprocess.Popen([sys.executable, __file__, "bare-controller", str(lst.getsockname()[1])],
                             stdout=subprocess.PIPE)
    cpu0 = time.process_time()
    conn, _ = lst.accept()
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    plant = MassSpring()
    y = plant.reset()
    buf = bytearray()
    clock, times = time.perf_counter, []
    for k in range(n):
        t = clock()
        payload = msgpack.packb([5, k, *map(float, y)])
        conn.sendall(HDR.pack(len(payload)) + payload)
        _, _, u = msgpack.unpackb(_recv_frame(conn, buf))
        y = plant.step([u])
        times.append(clock() - t)
    cpu = {"plant": time.process_time() - cpu0}
    conn.close()
    out, _ = child.communicate(timeout=10)
    cpu["controller"] = float(out.split()[-1])
    lst.close()
    return times, cpu


# --- the job through the framework ------------------------------------------------------------

def library_controller(endpoint: str, profile: str | None) -> None:
    from controller_client.client import run_controller
    cpu0 = time.process_time()  # imports done: count the job only
    if profile:
        cProfile.runctx("run_controller(PDController(), endpoint, name='pd')", globals(),
                        {"run_controller": run_controller, "PDController": PDController, "endpoint": endpoint},
                        profile)
    else:
        run_controller(PDController(), endpoint, name="pd")
    print(time.process_time() - cpu0, flush=True)  # the parent reads this process's CPU time


def library_job(n: int, out: Path, profile_plant: str | None = None, profile_ctl: str | None = None) -> dict:
    from plant_server.api import serve_plant
    children = []

    def start(address: str) -> None:
        cmd = [sys.executable, __file__, "library-controller", address] + ([profile_ctl] if profile_ctl else [])
        children.append(subprocess.Popen(cmd, stdout=subprocess.PIPE))

    def job():
        return serve_plant(MassSpring(), n_steps=n, endpoint="tcp://127.0.0.1:0", out_dir=out, on_listening=start)
    cpu0, kids0 = time.process_time(), os.times()
    if profile_plant:
        prof = cProfile.Profile()
        summary = prof.runcall(job)
        prof.dump_stats(profile_plant)
    else:
        summary = job()
    cpu = {"plant": time.process_time() - cpu0}
    for c in children:
        out, _ = c.communicate(timeout=30)
        cpu["controller"] = float(out.split()[-1]) if out.split() else float("nan")
    kids = os.times()
    # The trace writer: every child's CPU but the controller's
    cpu["writer"] = (kids.children_user + kids.children_system - kids0.children_user - kids0.children_system
                     - cpu["controller"])
    summary["cpu_s"] = cpu
    return summary


def pct(values, p):
    s = sorted(values)
    return s[min(len(s) - 1, int(p * (len(s) - 1)))]


def print_profile(path: str, title: str) -> None:
    print(f"\n--- cProfile, {title}: the 25 largest own times ---")
    pstats.Stats(path).strip_dirs().sort_stats("tottime").print_stats(25)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=6, help="runs of each job, in ABBA order")
    ap.add_argument("--no-pin", action="store_true")
    ap.add_argument("--profile", choices=("plant", "controller"))
    args = ap.parse_args()
    if not args.no_pin:
        from plant_server.launch import pin_to_one_cpu
        print(f"pinned to CPU {pin_to_one_cpu()}")
    print(f"load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        if args.profile:
            path = str(Path(tmp) / "prof")
            library_job(args.steps, Path(tmp) / "run", profile_plant=path if args.profile == "plant" else None,
                        profile_ctl=path if args.profile == "controller" else None)
            print_profile(path, f"the {args.profile}'s process, {args.steps} steps")
            return
        rows, cpus = [], []
        for i in range(args.repeat):
            # ABBA: this machine's speed drifts by tens of percent over seconds; each pair's
            # ratio compares neighbours in time, and the median of the pairs is the figure.
            if i % 2:
                s = library_job(args.steps, Path(tmp) / f"run{i}")
                bare, bare_cpu = bare_job(args.steps)
            else:
                bare, bare_cpu = bare_job(args.steps)
                s = library_job(args.steps, Path(tmp) / f"run{i}")
            lib_mean = 1 / s["steps_per_s"]
            rows.append((statistics.mean(bare), pct(bare, 0.5), pct(bare, 0.99),
                         lib_mean, s["step_time_us"]["p50"] / 1e6, s["step_time_us"]["p99"] / 1e6))
            cpus.append((bare_cpu, s["cpu_s"]))
    print(f"\n{'run':>4s} {'bare µs mean/p50/p99':>24s} {'library µs mean/p50/p99':>26s} {'ratio mean':>11s} {'ratio p50':>10s}")
    for i, (bm, b50, b99, lm, l50, l99) in enumerate(rows):
        print(f"{i:4d} {bm * 1e6:8.1f}{b50 * 1e6:8.1f}{b99 * 1e6:8.1f} {lm * 1e6:10.1f}{l50 * 1e6:8.1f}{l99 * 1e6:8.1f}"
              f" {lm / bm:10.2f}x {l50 / b50:9.2f}x")
    print(f"median of {len(rows)} pairs: {statistics.median(r[3] / r[0] for r in rows):.2f}x mean, "
          f"{statistics.median(r[4] / r[1] for r in rows):.2f}x p50 (codec: {IMPLEMENTATION})")
    n = args.steps
    print("\nCPU µs per step (from the connection on; the writer's start-up included): bare plant / controller; library plant / "
          "controller / trace writer")
    for i, (b, lib) in enumerate(cpus):
        print(f"{i:4d} {b['plant'] / n * 1e6:8.1f} {b['controller'] / n * 1e6:8.1f};"
              f" {lib['plant'] / n * 1e6:8.1f} {lib['controller'] / n * 1e6:8.1f} {lib['writer'] / n * 1e6:8.1f}")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["bare-controller"]:
        bare_controller(int(sys.argv[2]))
    elif sys.argv[1:2] == ["library-controller"]:
        library_controller(sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else None)
    else:
        main()
