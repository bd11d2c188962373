"""plant-server calibrate on a real Dask cluster, with a tiny budget: the parameter file is
byte for byte the local executor's after a worker was killed in the middle of a run (the
run began again elsewhere), and after a Ctrl-C and a resume with --reuse (no run simulated
twice). The table is made from a known parameter set, as in calibration/test_calibrate.py."""
from __future__ import annotations

import signal
import shutil
from collections import Counter

import pytest
from tests.plant_server.cluster.cluster_kit import entries, finish, kill_worker, start, wait_for

from plant_server.calibration.steady import steady_stats

pytestmark = pytest.mark.processes

SPEEDS = (200.0, 250.0, 275.0, 300.0)
CASE = dict(catenary="SYT 7.0/9.8", direction="open", preload=50.0)
# 5 parameter sets at most, 4 speeds each: 20 runs of ~0.5 s (8 spans)
FIT = ("--fit", "k1=1500:4000:3200", "--fit", "c2=10:100:70", "--max-evals", "5", "--starts", "3",
       "--local-starts", "1", "--spans", "8", "--skip-spans", "1")


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    stats = [steady_stats(dict(model="thesis-2mass", **CASE, speed_kmh=v, actuator="none",
                               overrides={"k1": 2500.0, "c2": 40.0}, filter_hz=20.0, spans=4, skip_spans=1,
                               dt=1e-3, substeps=1)) for v in SPEEDS]
    arr = lambda key: "[" + ", ".join(repr(s[key]) for s in stats) + "]"  # noqa: E731
    path = tmp_path_factory.mktemp("truth") / "truth.toml"
    path.write_text(f'[synthetic]\ncatenary = "{CASE["catenary"]}"\ndirection = "{CASE["direction"]}"\n'
                    f'preload = {CASE["preload"]!r}\nspeed = {list(SPEEDS)!r}\nmean = {arr("mean")}\n'
                    f'std = {arr("std")}\nmax = {arr("stat_max")}\nmin = {arr("stat_min")}\n')
    return path


def _here(truth, d):
    """A working folder with the table, so that every fit writes the same relative paths."""
    d.mkdir(exist_ok=True)
    shutil.copy(truth, d / "truth.toml")
    return d


def _calibrate(*extra):
    return ("calibrate", "truth.toml", "--out", "fit.toml", *FIT, *extra)


@pytest.fixture(scope="module")
def local_fit(truth, tmp_path_factory):
    d = _here(truth, tmp_path_factory.mktemp("local"))
    rc, _, err = finish(start(*_calibrate("--quiet"), cwd=d))
    assert rc == 0, err
    return (d / "fit.toml").read_bytes(), {e["id"] for e in entries(d / "fit.runs.jsonl")}


@pytest.mark.slow
def test_a_worker_killed_mid_run_the_fit_is_the_local_one(truth, local_fit, dask_cluster, tmp_path):
    _, client, address = dask_cluster
    d = _here(truth, tmp_path)
    man = d / "fit.runs.jsonl"
    proc = start(*_calibrate("--executor", address), cwd=d)
    victim = wait_for(lambda: next((e for e in entries(man) if e["status"] == "running"), None), 600, proc)
    kill_worker(client, victim["worker"])  # the first batch keeps both workers busy for seconds
    rc, _, err = finish(proc)
    assert rc == 0, err
    assert (d / "fit.toml").read_bytes() == local_fit[0]
    began = Counter(e["id"] for e in entries(man) if e["status"] == "running")
    assert max(began.values()) >= 2  # a run killed with its worker began again
    ok = [e["id"] for e in entries(man) if e["status"] == "ok"]
    assert sorted(ok) == sorted(set(ok)) and set(ok) == local_fit[1]


@pytest.mark.slow
def test_a_fit_interrupted_then_resumed_simulates_only_what_is_missing(truth, local_fit, tmp_path):
    d = _here(truth, tmp_path)
    man = d / "fit.runs.jsonl"
    proc = start(*_calibrate("--executor", "dask-local:2"), cwd=d)
    wait_for(lambda: sum(e["status"] == "ok" for e in entries(man)) >= 4, 600, proc)
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    rc, _, err = finish(proc, 120)
    assert rc == 130 and "--reuse simulates only the others" in err, err
    assert not (d / "fit.toml").exists()
    first = {e["id"] for e in entries(man) if e["status"] == "ok"}
    assert 4 <= len(first) < len(local_fit[1])
    n_lines = len(entries(man))

    rc, _, err = finish(start(*_calibrate("--executor", "dask-local:2", "--reuse"), cwd=d))
    assert rc == 0, err
    assert (d / "fit.toml").read_bytes() == local_fit[0]
    second = entries(man)[n_lines:]
    assert not first & {e["id"] for e in second}  # nothing done before began or ran again
    assert first | {e["id"] for e in second if e["status"] == "ok"} == local_fit[1]
