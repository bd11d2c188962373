"""Study throughput by executor: runs per minute of the same uniform study (passive and pd at
eight speeds, CI-study runs of --duration s, no references added) with the local executor
and with 1, 2 Dask workers here, and what N hosts would give by the measured per-run cost.

    python bench/study_scale.py [--duration 3] [--configs local:1,local:2,dask-local:1,dask-local:2]
    python bench/study_scale.py --profiler    # Dask's statistical profiler on vs off, one worker

Each configuration is the real command (`python -m plant_server study ... --executor ...
--quiet`) in its own process, timed from start to exit: it includes starting the Dask
cluster. Per run: the mean wall time of a case on its worker (study.json), and the CPU time of the
whole command (every process it waited for: pool workers, Dask workers, controllers, trace
writers) divided by the runs, cluster start included. The client's
own cost per run (unpacking a shipped results folder, the manifest line) is measured
apart: it bounds what one client can take in; so is Dask's own cost per task (200 trivial
tasks through the same driver on a dask-local:2 cluster) and the time to start that
cluster. Numbers, not assertions: not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plant_server.cluster.bundle import pack, unpack  # noqa: E402
from plant_server.cluster.manifest import Manifest  # noqa: E402

SPEEDS = (200.0, 210.0, 220.0, 230.0, 240.0, 250.0, 260.0, 270.0)


def study_file(tmp: Path, duration: float) -> Path:
    base = (ROOT / "scenarios" / "study" / "ci-study.toml").read_text()
    scenario = base[base.index("[run]"):].replace("duration = 3.0", f"duration = {duration!r}")
    path = tmp / "scale.toml"
    path.write_text('[study]\nname = "scale"\nbaseline = false\n\n[[study.case]]\ncontroller = ["passive", "pd"]\n'
                    f'model = "thesis-2mass"\nspeed = {list(SPEEDS)!r}\nactuator = "frame"\n\n' + scenario)
    return path


def run(study: Path, config: str, tmp: Path, tag: str | None = None) -> dict:
    kind, _, n = config.partition(":")
    out = tmp / (tag or config.replace(":", "-"))
    where = ["--jobs", n] if kind == "local" else ["--executor", config]
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "plant_server", "study", str(study), "--out", str(out), "--runs",
                           str(out / "runs"), "--no-plots", "--quiet", *where], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)  # the command and all it waited for
    if proc.returncode != 0:
        raise SystemExit(f"{config}: exit {proc.returncode}\n{proc.stderr[-2000:]}")
    rows = json.loads((out / "study.json").read_text())["rows"]
    return {"config": config, "runs": len(rows), "wall": wall, "cpu": cpu,
            "per_run": statistics.mean(r["wall_s"] for r in rows),
            "folder": out / "runs" / rows[0]["scenario"]}


def client_cost(folder: Path, tmp: Path, n: int = 20) -> float:
    """s per run the client spends taking in a shipped run: unpack its folder, one manifest line."""
    data = pack(folder, "trace")
    m = Manifest(tmp / "bench-manifest.jsonl")
    t0 = time.perf_counter()
    for i in range(n):
        unpack(data, tmp / "unpacked" / f"case-{i}")
        m.record(f"case-{i}", "ok", row={"std": 1.0, "results": str(folder)})
    m.close()
    return (time.perf_counter() - t0) / n


def dask_costs(n: int = 200) -> tuple[float, float]:
    """(s to start and stop a dask-local:2 cluster, s per trivial task through drive())."""
    from plant_server.cluster.dask_backend import open_dask
    from plant_server.cluster.drive import Job, drive
    from plant_server.cluster.spec import parse_executor
    t0 = time.perf_counter()
    backend = open_dask(parse_executor("dask-local:2"), retries=2)
    start = time.perf_counter() - t0
    try:
        drive(backend, [Job("warm", abs, -1)], on_done=lambda o: None)
        t0 = time.perf_counter()
        drive(backend, [Job(f"t{i}", abs, -i) for i in range(n)], on_done=lambda o: None, poll_s=0.01)
        per_task = (time.perf_counter() - t0) / n
    finally:
        t0 = time.perf_counter()
        backend.close()
        start += time.perf_counter() - t0
    return start, per_task


def profiler_effect(study: Path, tmp: Path, repeats: int = 2) -> list[tuple[bool, float]]:
    """(profiler on?, mean wall per run) on a one-worker cluster of our own, on and off in turn."""
    import dask
    from distributed import Client, LocalCluster
    out = []
    for i in range(repeats):
        for on in (True, False):
            with dask.config.set({"distributed.worker.profile.enabled": on}):
                with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as c, \
                        Client(c):
                    r = run(study, "dask://" + c.scheduler_address.removeprefix("tcp://"), tmp, tag=f"prof-{on}-{i}")
            out.append((on, r["per_run"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=3.0, help="s of simulated time per run (3: the CI study's)")
    ap.add_argument("--configs", default="local:1,local:2,dask-local:1,dask-local:2")
    ap.add_argument("--hosts", default="1,4,16,64", help="host counts for the projection")
    ap.add_argument("--host-cpus", type=int, default=2, help="CPUs of a worker host in the projection")
    ap.add_argument("--profiler", action="store_true", help="only: the study on one Dask worker with Dask's "
                    "statistical profiler on and off, twice each")
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs here, load average {os.getloadavg()[0]:.1f} at the start")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        study = study_file(tmp, args.duration)
        if args.profiler:
            for on, per_run in profiler_effect(study, tmp):
                print(f"Dask profiler {'on ' if on else 'off'}: {per_run:.2f} s per run")
            print(f"load average {os.getloadavg()[0]:.1f} at the end")
            return
        results = [run(study, c, tmp) for c in args.configs.split(",")]
        client_s = client_cost(results[-1]["folder"], tmp)
        start_s, task_s = dask_costs()
        print(f"load average {os.getloadavg()[0]:.1f} at the end\n")
        print("| executor | runs | wall [s] | runs/min | wall per run on its worker [s] | CPU per run [s] |")
        print("|---|---:|---:|---:|---:|---:|")
        for r in results:
            print(f"| {r['config']} | {r['runs']} | {r['wall']:.1f} | {60 * r['runs'] / r['wall']:.1f} | "
                  f"{r['per_run']:.2f} | {r['cpu'] / r['runs']:.2f} |")
        print(f"\nclient cost per run (unpack a shipped run of trace level, one manifest line): "
              f"{1e3 * client_s:.1f} ms")
        print(f"Dask's cost per task (200 trivial tasks through the driver on dask-local:2): {1e3 * task_s:.1f} ms; "
              f"starting and stopping a dask-local:2 cluster: {start_s:.1f} s")
        one = next((r for r in results if r["config"] == "dask-local:1"), None) or \
            next((r for r in results if r["config"] == "local:1"), results[0])
        per_host = args.host_cpus * 60 / one["per_run"]
        cap = 60 / (client_s + task_s)
        print(f"\nprojection: a run costs {one['per_run']:.2f} s on its worker ({one['config']}: one at a time, "
              f"{one['cpu'] / one['runs']:.2f} CPU s each, plant and controller taking turns), so a host of "
              f"{args.host_cpus} CPUs with one worker per CPU gives {per_host:.0f} runs/min; one client takes in at "
              f"most "
              f"{cap:,.0f} runs/min (its cost per run plus Dask's per task)")
        print("| hosts | runs/min | limited by the client? |")
        print("|---:|---:|---|")
        for n in (int(h) for h in args.hosts.split(",")):
            rate = n * per_host
            print(f"| {n} | {min(rate, cap):,.0f} | {'yes' if rate > cap else 'no'} |")


if __name__ == "__main__":
    main()
