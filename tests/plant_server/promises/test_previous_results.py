"""Item 5: a run that fails to start keeps the previous results of its folder; a run that starts
replaces them all (no stale plots); only files pantocosim wrote are ever removed."""
import subprocess

import pytest

from tests.plant_server.run_kit import CI, py

pytestmark = pytest.mark.processes

FILES = ("trace.csv", "summary.json", "events.jsonl", "recording.msgpack", "run.json")


def _run(out, *args, cmd="run"):
    extra = ("--endpoint", "tcp://127.0.0.1:0") if cmd == "serve" else ()
    return subprocess.run(py("plant_server", cmd, str(CI / "passive.toml"), *extra, "--out", str(out), "--quiet",
                             "--no-pin", "--set", "run.duration=0.5", *args),
                          capture_output=True, text=True, timeout=180)


def _snapshot(out):
    return {f: (out / f).read_bytes() for f in FILES}


def test_a_failed_start_keeps_the_previous_results(tmp_path):
    out = tmp_path / "res"
    assert _run(out, "--no-plots").returncode == 0
    before = _snapshot(out)
    r = _run(out, "--set", "run.connect_timeout=0.5", cmd="serve")  # nobody comes
    assert r.returncode == 1 and "previous results" in r.stderr, r.stderr
    assert _snapshot(out) == before
    r = _run(out, "--set", "controller.params.kpp=3")  # refused before anything
    assert r.returncode == 2 and "controller.params" in r.stderr, r.stderr
    r = _run(out, "--set", "controller.name=nope.py:X")
    assert r.returncode == 2 and "nope.py" in r.stderr, r.stderr
    assert _snapshot(out) == before
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES + ("controller-passive.log",))


def test_a_run_that_starts_replaces_every_old_file_plots_included(tmp_path):
    out = tmp_path / "res"
    assert _run(out).returncode == 0
    assert any((out / "plots").glob("*.png"))
    r = _run(out, "--no-plots", "--set", "output.recording=false")
    assert r.returncode == 0, r.stderr
    assert not (out / "plots").exists() and not (out / "recording.msgpack").exists()
    assert (out / "trace.csv").is_file()


def test_a_folder_pantocosim_did_not_write_is_left_alone(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "trace.csv").write_text("my own data\n")
    (out / "events.jsonl").write_text("{}\n")
    r = _run(out, "--no-plots")
    assert r.returncode == 2 and "not a pantocosim results folder" in r.stderr, r.stderr
    assert (out / "trace.csv").read_text() == "my own data\n" and (out / "events.jsonl").read_text() == "{}\n"
