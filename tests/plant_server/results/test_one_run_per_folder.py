"""Issue 23 item 3: one run per results folder, with real processes. A second run into a folder
in use is refused (exit 2, the holder's pid and command, what to do) and the first run's results
are its own; pantocosim.run does not replace a CLI run unless told to; an export of the old run
goes when a new run starts; `study --out` owns its runs; `replay` leaves no temporary folder."""
import json
import os
import subprocess
import sys
import time

import pytest

import pantocosim
from tests.kit import ROOT
from plant_server.results.folder_lock import LOCK_FILE, FolderInUse, FolderLock
from plant_server.results.previous import ResultsExist
from plant_server.results.trace import read_trace
from tests.plant_server.run_kit import CI, controller, py, serve, summary

pytestmark = pytest.mark.processes  # real runs: the trace writer is a process of its own

PASSIVE = CI / "passive.toml"


def cli(*args, cwd, env=None, timeout=180):
    return subprocess.run(py("plant_server", *args), capture_output=True, text=True, cwd=cwd, timeout=timeout,
                          env=dict(os.environ, **(env or {})))


def holder(folder, timeout=60.0) -> dict:
    """What the live run holding `folder` wrote in its lock file."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            data = json.loads((folder / LOCK_FILE).read_text() or "{}")
            if data.get("pid"):
                return data
        except (OSError, ValueError):
            pass
        time.sleep(0.02)
    raise AssertionError(f"no run took {folder}/{LOCK_FILE} in {timeout} s")


GATE = """
import os, time

class Gate:
    \"\"\"Passive, but its first answer waits until the file GATE_FILE exists (at most 60 s).\"\"\"
    def reset(self, welcome):
        self.zero = [0.0] * len(welcome.controls)

    def __call__(self, k, y):
        deadline = time.monotonic() + 60.0
        while k == 0 and not os.path.exists(os.environ["GATE_FILE"]) and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.zero
"""


def test_a_second_run_into_a_folder_in_use_is_refused_and_the_first_keeps_its_results(tmp_path):
    shared, gate = tmp_path / "shared", tmp_path / "open"
    (tmp_path / "gate.py").write_text(GATE)
    # The first run's controller holds step 0 until the gate opens: the run holds the folder that long.
    first = subprocess.Popen(py("plant_server", "run", str(PASSIVE), "--out", str(shared), "--no-plots", "--quiet",
                                "--no-pin", "--set", "controller.name=gate.py:Gate", "--set", "run.duration=1.0"),
                             cwd=tmp_path, stderr=subprocess.PIPE, text=True,
                             env=dict(os.environ, GATE_FILE=str(gate)))
    try:
        held = holder(shared)
        assert held["pid"] == first.pid and "python -m plant_server run" in held["command"]
        second = cli("run", str(PASSIVE), "--out", str(shared), "--no-plots", "--quiet", "--no-pin",
                     "--set", "run.duration=0.5", cwd=tmp_path)
        assert first.poll() is None  # the first was still running when the second was refused
        assert second.returncode == 2, second.stderr
        err = second.stderr
        assert "in use by another run" in err and f"pid {first.pid}" in err and "python -m plant_server run" in err
        assert "--out DIR" in err and "Traceback" not in err
        gate.touch()
        assert first.wait(timeout=120) == 0, first.stderr.read()
    finally:
        first.kill()
        first.wait()
    alone = cli("run", str(PASSIVE), "--out", str(tmp_path / "alone"), "--no-plots", "--quiet", "--no-pin",
                "--set", "run.duration=1.0", cwd=tmp_path)
    assert alone.returncode == 0, alone.stderr
    s, ref = summary(shared), summary(tmp_path / "alone")
    assert s["complete"] and s["steps"] == 1000 and s["controllers"][0]["name"] == "gate.py:Gate"
    # The first run's statistics and trace are those of the same (passive) run made alone: nothing mixed in.
    assert s["contact_force"] == ref["contact_force"]
    mine, theirs = (read_trace(d / "trace.csv", columns=("k", "contact_force", "z_head"))
                    for d in (shared, tmp_path / "alone"))
    assert all((mine[c] == theirs[c]).all() for c in ("k", "contact_force", "z_head"))
    assert not (shared / LOCK_FILE).exists()  # released by the finished run


def test_a_serve_waiting_for_its_controller_holds_the_folder(tmp_path):
    shared = tmp_path / "shared"
    first, ep = serve(shared, "--set", "run.duration=0.3")
    try:
        assert "serve" in holder(shared)["command"]
        second = cli("run", str(PASSIVE), "--out", str(shared), "--no-plots", "--quiet", "--no-pin",
                     "--set", "run.duration=0.2", cwd=tmp_path)
        assert second.returncode == 2 and f"pid {first.pid}" in second.stderr, second.stderr
        ctl = controller("passive", ep)
        assert first.wait(timeout=120) == 0, first.stderr.read()
        ctl.wait(timeout=30)
    finally:
        first.kill()
        first.wait()
    assert summary(shared)["steps"] == 300


def test_a_killed_run_leaves_no_lock_behind(tmp_path):
    out = tmp_path / "killed"
    p, _ = serve(out)
    holder(out)
    p.kill()  # SIGKILL: no cleanup ran
    p.wait(timeout=30)
    with FolderLock(out) as lock:  # the kernel released the flock with the process
        assert lock.held or sys.platform == "win32"


def test_two_runs_in_one_process_exclude_each_other(tmp_path):
    with FolderLock(tmp_path / "d", what="first"):
        with pytest.raises(FolderInUse, match=rf"pid {os.getpid()}: first"):
            FolderLock(tmp_path / "d")
    FolderLock(tmp_path / "d").release()  # free again


def test_pantocosim_run_does_not_replace_a_cli_run_unless_told(tmp_path):
    d = tmp_path / "d"
    r = cli("run", str(PASSIVE), "--out", str(d), "--quiet", "--no-pin", "--set", "run.duration=0.3", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    before = {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}
    plots = sorted(p.name for p in (d / "plots").iterdir())
    assert plots
    with pytest.raises(ResultsExist, match=r"plant-server run.*overwrite=True"):
        pantocosim.run(PASSIVE, set={"run.duration": 0.2}, out=d)
    assert {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()} == before  # untouched
    assert sorted(p.name for p in (d / "plots").iterdir()) == plots
    replaced = pantocosim.run(PASSIVE, set={"run.duration": 0.2}, out=d, overwrite=True)
    assert replaced.trace.n_rows == 200 and not (d / "plots").exists()
    again = pantocosim.run(PASSIVE, set={"run.duration": 0.1}, out=d)  # its own run: replaced, as a rerun cell
    assert again.trace.n_rows == 100


def test_an_export_of_the_old_run_goes_when_a_new_run_starts(tmp_path):
    d = tmp_path / "d"
    assert cli("run", str(PASSIVE), "--out", str(d), "--no-plots", "--quiet", "--no-pin",
               "--set", "run.duration=0.3", cwd=tmp_path).returncode == 0
    for fmt in ("mat", "npz"):
        r = cli("export", str(d), "--format", fmt, cwd=tmp_path)
        assert r.returncode == 0 and (d / f"trace.{fmt}").is_file(), r.stderr
    r = cli("run", str(PASSIVE), "--out", str(d), "--no-plots", "--quiet", "--no-pin", "--set", "run.duration=0.2",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert not (d / "trace.mat").exists() and not (d / "trace.npz").exists()
    assert summary(d)["steps"] == 200


def test_two_studies_with_different_out_own_their_runs(tmp_path):
    for name in ("a", "b"):
        r = cli("study", str(PASSIVE), "--out", name, "--transport", "inline", "--no-plots", "--quiet", "--no-pin",
                "--set", "run.duration=0.3", "--jobs", "1", cwd=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
    for name in ("a", "b"):
        runs = tmp_path / name / "runs"
        cases = [p for p in runs.iterdir() if p.is_dir()]
        assert len(cases) == 1 and (cases[0] / "trace.csv").is_file()
        assert (runs / ".gitignore").read_text().splitlines()[-1] == "*"
        rows = json.loads((tmp_path / name / "study.json").read_text())["rows"]
        assert all(os.path.realpath(tmp_path / row["results"]).startswith(str(runs.resolve())) for row in rows)
    assert not (tmp_path / "results").exists()  # nothing in the shared default folder


def test_replay_leaves_nothing_in_the_temporary_folder_unless_kept(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {"TMPDIR": str(tmp)}
    r = cli("replay", str(PASSIVE), cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert list(tmp.iterdir()) == []
    r = cli("replay", str(PASSIVE), "--keep", cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    kept = [p for p in tmp.iterdir()]
    assert len(kept) == 1 and kept[0].name.startswith("replay-") and f"{kept[0]}/" in r.stderr
    assert (kept[0] / "summary.json").is_file()


def test_the_study_and_replay_help_say_where_the_runs_go(run_cli):
    assert "OUT/runs" in run_cli("plant_server", "study", "--help").stdout
    assert "--keep" in run_cli("plant_server", "replay", "--help").stdout


def test_docs_say_it():
    results = (ROOT / "docs" / "results.md").read_text()
    assert LOCK_FILE in results and "overwrite=True" in (ROOT / "docs" / "python-api.md").read_text()
