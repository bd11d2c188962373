"""plant-server study on a real Dask cluster (LocalCluster, worker processes): the CI study's
table is the local executor's, after a Ctrl-C and a resume, and after a worker was killed in
the middle of a case; a case whose workers die more often than allowed is a failed row with
the reason; no worker at all ends the tasks instead of waiting; a daemonic Dask worker can
start the processes a run needs (subprocess), not multiprocessing children."""
from __future__ import annotations

import json
import signal
from collections import Counter

import pytest
from tests.plant_server.cluster.cluster_kit import CI_STUDY, entries, finish, kill_worker, start, table, wait_for
from tests.plant_server.studies.study_kit import ci_table

pytestmark = pytest.mark.processes


def _study(out, *extra):
    return ("study", str(CI_STUDY), "--out", str(out), "--runs", str(out / "runs"), "--no-plots", *extra)


@pytest.fixture
def local_table(ci_study_run):
    """The local executor's table of the CI study (run once for tests/plant_server/: conftest.py)."""
    assert ci_study_run["rows"], ci_study_run["proc"].stderr
    return ci_table(ci_study_run)


def _began(manifest) -> Counter:
    return Counter(e["id"] for e in entries(manifest) if e["status"] == "running")


@pytest.mark.slow
def test_dask_local_study_interrupted_then_resumed_runs_only_the_missing_cases(local_table, tmp_path):
    man = tmp_path / "runs" / "manifest.jsonl"
    proc = start(*_study(tmp_path, "--executor", "dask-local:2"), cwd=tmp_path)
    wait_for(lambda: sum(e["status"] == "ok" for e in entries(man)) >= 2, 600, proc)
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    rc, _, err = finish(proc, 120)
    assert rc == 130 and "--reuse runs only the others" in err, err
    assert "WARNING" not in err and "Traceback" not in err, err  # Dask's own noise stays Dask's
    assert not (tmp_path / "table.csv").exists()
    done = {e["id"] for e in entries(man) if e["status"] == "ok"}
    before = _began(man)
    assert 2 <= len(done) < len(local_table)

    rc, _, err = finish(start(*_study(tmp_path, "--executor", "dask-local:2", "--reuse"), cwd=tmp_path))
    assert rc == 0, err
    assert table(tmp_path) == local_table
    rows = json.loads((tmp_path / "study.json").read_text())["rows"]
    assert {r["scenario"] for r in rows if r.get("reused")} == done
    after = _began(man)
    for r in rows:  # the done ones did not begin again, every other one did
        assert (after[r["scenario"]] == before[r["scenario"]]) == (r["scenario"] in done), r["scenario"]
        assert (tmp_path / "runs" / r["scenario"] / "trace.csv").exists()  # shipped back (--ship trace)


@pytest.mark.slow
def test_a_worker_killed_mid_case_the_case_runs_again_and_the_table_is_the_same(local_table, dask_cluster,
                                                                                  tmp_path):
    _, client, address = dask_cluster
    man = tmp_path / "runs" / "manifest.jsonl"
    proc = start(*_study(tmp_path, "--executor", address), cwd=tmp_path)
    victim = wait_for(lambda: next((e for e in entries(man) if e["status"] == "running"
                                    and e["id"].startswith("lqr-tv")), None), 600, proc)
    kill_worker(client, victim["worker"])  # lqr-tv designs its gains for seconds: killed mid-case
    rc, _, err = finish(proc)
    assert rc == 0, err
    assert table(tmp_path) == local_table
    mine = [e for e in entries(man) if e["id"] == victim["id"]]
    began = [e["worker"] for e in mine if e["status"] == "running"]
    # Began again elsewhere; on a loaded machine Dask's nanny may lose the restarted worker too,
    # and the case then begins a third time: the count is a range, the table is the truth.
    assert len(began) >= 2 and began[0] == victim["worker"] != began[1]
    assert mine[-1]["status"] == "ok" and mine[-1]["attempts"] == len(began)


@pytest.mark.slow
def test_a_case_lost_more_often_than_allowed_is_a_failed_row_with_the_reason(tmp_path):
    from distributed import Client, LocalCluster
    man = tmp_path / "runs" / "manifest.jsonl"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      scheduler_kwargs={"allowed_failures": 0}, local_directory=tmp_path / "dask") as cluster, Client(cluster) as client:
        proc = start(*_study(tmp_path, "--only", "lqr-tv_thesis-2mass*", "--executor",
                             cluster.scheduler_address.replace("tcp://", "dask://")), cwd=tmp_path)
        victim = wait_for(lambda: next((e for e in entries(man) if e["status"] == "running"
                                        and e["id"].startswith("lqr-tv")), None), 600, proc)
        kill_worker(client, victim["worker"])
        rc, out, err = finish(proc)
    assert rc == 1, err  # a case failed: the table says which and why
    rows = {r["scenario"]: r for r in table(tmp_path)}
    assert set(rows) == {"lqr-tv_thesis-2mass_frame_250", "passive_thesis-2mass_frame_250"}
    lost = rows["lqr-tv_thesis-2mass_frame_250"]
    assert lost["status"] == "failed" and "lost: the Dask worker running it died, 1 time" in lost["error"]
    assert victim["worker"] in lost["error"] and rows["passive_thesis-2mass_frame_250"]["status"] == "ok"
    assert "**failed**" in out


def test_no_worker_at_all_ends_the_tasks_instead_of_waiting(monkeypatch, tmp_path):
    from distributed import Client, LocalCluster

    from plant_server.cluster import dask_backend
    from plant_server.cluster.drive import Job, drive
    from plant_server.cluster.spec import parse_executor
    monkeypatch.setattr(dask_backend, "NO_WORKER_S", 0.5)
    with LocalCluster(n_workers=0, processes=True, dashboard_address=":0", local_directory=tmp_path) as cluster, Client(cluster) as client:
        backend = dask_backend.DaskBackend(client, spec=parse_executor("dask://127.0.0.1:1"))
        got = []
        drive(backend, [Job("a", abs, -1), Job("b", abs, -2)], on_done=got.append)
        backend.client.unsubscribe_topic(dask_backend.TOPIC)
    assert sorted(o.tid for o in got) == ["a", "b"]
    assert all(o.lost and "no Dask worker" in o.error for o in got)


def _children_on_a_worker() -> dict:
    import multiprocessing as mp
    import subprocess
    import sys
    out = {"daemon": mp.current_process().daemon}
    out["subprocess"] = subprocess.run([sys.executable, "-c", "print('child')"], capture_output=True,
                                       text=True, timeout=60).stdout.strip()
    try:
        p = mp.get_context("spawn").Process(target=print)
        p.start()
        p.join(60)
        out["multiprocessing"] = "ok"
    except AssertionError as e:
        out["multiprocessing"] = str(e)
    return out


def test_a_dask_worker_starts_subprocesses_but_no_multiprocessing_children(dask_cluster):
    """Why a case works on a worker: its controller and trace writer are subprocess.Popen
    children; a daemonic worker (distributed.worker.daemon, default True) cannot have
    multiprocessing children, so a run must never use a process pool inside a worker."""
    _, client, _ = dask_cluster
    got = client.submit(_children_on_a_worker, pure=False).result(timeout=120)
    assert got == {"daemon": True, "subprocess": "child",
                   "multiprocessing": "daemonic processes are not allowed to have children"}
