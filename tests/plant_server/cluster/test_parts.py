"""The pieces of plant_server/cluster one by one, without Dask: the --executor forms, the
manifest (last line wins, a cut line is skipped), what each --ship level ships, the local
pool starting a task again after its process died, the progress counters, a calibration's
runs taken from the manifest instead of run again."""
from __future__ import annotations

import io
import os
from pathlib import Path

import pytest

from plant_server.cluster.backends import LocalBackend
from plant_server.cluster.bundle import pack, shipped_files, unpack
from plant_server.cluster.drive import Job, drive
from plant_server.cluster.evaluations import Evaluations
from plant_server.cluster.manifest import Manifest
from plant_server.cluster.progress import RunsProgress
from plant_server.cluster.spec import parse_executor


@pytest.mark.parametrize("text, kind, address, workers", [
    ("local", "local", None, None),
    ("dask://10.0.0.5:8786", "dask", "tcp://10.0.0.5:8786", None),
    ("dask+tls://sched.lab:8786", "dask", "tls://sched.lab:8786", None),
    ("dask://[::1]:8786", "dask", "tcp://[::1]:8786", None),
    ("dask-local:3", "dask-local", None, 3),
])
def test_executor_forms(text, kind, address, workers):
    spec = parse_executor(text)
    assert (spec.kind, spec.address, spec.workers, spec.is_dask) == (kind, address, workers, kind != "local")


@pytest.mark.parametrize("text, says", [
    ("dask-local:0", "N must be >= 1"), ("dask://host", "dask://HOST:PORT"), ("dask://h:99999", "out of range"),
    ("ray://h:1", "expected local, dask://HOST:PORT"), ("", "expected local"),
])
def test_bad_executor_says_what_is_allowed(text, says):
    with pytest.raises(ValueError, match=says.replace("+", r"\+")):
        parse_executor(text)


def test_manifest_last_line_wins_and_a_cut_line_is_skipped(tmp_path):
    m = Manifest(tmp_path / "sub" / "manifest.jsonl")
    m.record("a", "running", worker="w1")
    m.record("b", "ok", row={"std": 1.5})
    m.record("a", "ok", row={"std": 2.5})
    m.close()
    with open(m.path, "a") as fh:
        fh.write('{"id": "c", "status": "o')  # a crash in the middle of a line
    got = Manifest(m.path).load()
    assert set(got) == {"a", "b"} and got["a"]["status"] == "ok" and got["a"]["row"] == {"std": 2.5}
    assert Manifest(tmp_path / "none.jsonl").load() == {}


def _folder(d: Path) -> Path:
    for name, size in (("summary.json", 10), ("run.json", 10), ("events.jsonl", 5), ("controller-pd.log", 3),
                       ("trace.csv", 1000), ("shadow.csv", 50), ("recording.msgpack", 800), ("plots/f.png", 30)):
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        (d / name).write_bytes(os.urandom(size))
    return d


def test_ship_levels_select_the_files(tmp_path):
    d = _folder(tmp_path / "run")
    small = {"summary.json", "run.json", "events.jsonl", "controller-pd.log"}
    names = lambda level: {p.as_posix() for p in shipped_files(d, level)}  # noqa: E731
    assert names("none") == set()
    assert names("summary") == small
    assert names("trace") == small | {"trace.csv", "shadow.csv"}
    assert names("all") == small | {"trace.csv", "shadow.csv", "recording.msgpack", "plots/f.png"}
    with pytest.raises(ValueError, match="--ship"):
        shipped_files(d, "everything")


def test_pack_and_unpack_replace_the_folder(tmp_path):
    d = _folder(tmp_path / "run")
    dest = tmp_path / "client" / "case"
    dest.mkdir(parents=True)
    (dest / "stale.txt").write_text("from an older run")
    unpack(pack(d, "trace"), dest)
    assert sorted(p.name for p in dest.iterdir()) == sorted(["summary.json", "run.json", "events.jsonl",
                                                             "controller-pd.log", "trace.csv", "shadow.csv"])
    assert (dest / "trace.csv").read_bytes() == (d / "trace.csv").read_bytes()
    assert [p.name for p in dest.parent.iterdir()] == ["case"]  # no temporary folder left beside it


def die_once(marker: str) -> str:
    """Kills its own process the first time (as a crash would), answers the second time."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(9)
    return "answered"


def always_die(_):
    os._exit(9)


def square(x):
    return x * x


@pytest.mark.processes
def test_local_pool_starts_a_task_again_after_its_process_died(tmp_path):
    backend = LocalBackend(2, retries=2)
    got = {}
    try:
        drive(backend, [Job("once", die_once, str(tmp_path / "m")), Job("always", always_die, None),
                        Job("sq", square, 7)], on_done=lambda o: got.setdefault(o.tid, o))
    finally:
        backend.close()
    assert got["once"].result == "answered" and got["once"].error is None and got["once"].attempts >= 2
    assert got["always"].lost and got["always"].attempts == 3 and "died (3 times)" in got["always"].error
    assert got["sq"].result == 49  # the others in the broken pool were run again too


def test_progress_lines_carry_the_counters_off_a_terminal():
    buf = io.StringIO()
    p = RunsProgress(4, stream=buf)
    p.add_done(True, reused=True)
    p.set_running(2)
    p.finished(True, "[2/4] a: ok")
    p.finished(False, "[3/4] b: failed")
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("[2/4] a: ok  | 2/4 done, 2 running, 0 failed (1 reused), ")
    assert lines[1].startswith("[3/4] b: failed  | 3/4 done, 2 running, 1 failed (1 reused), ")
    assert p.ran == 2 and p.done == 3 and p.rate() > 0 and lines[1].endswith("runs/min")


def test_evaluations_take_what_the_manifest_has(tmp_path):
    calls = []

    def sim(case):
        calls.append(case["x"])
        return {"y": case["x"] * 0.1}

    path = tmp_path / "fit.runs.jsonl"
    first = Evaluations(manifest=Manifest(path))
    assert first.map(sim, [{"x": 1}, {"x": 2}]) == [{"y": 0.1}, {"y": 0.2}]
    first.shutdown()
    again = Evaluations(manifest=Manifest(path), reuse=True)
    assert again.map(sim, [{"x": 2}, {"x": 3}, {"x": 1}]) == [{"y": 0.2}, {"y": 0.30000000000000004}, {"y": 0.1}]
    assert calls == [1, 2, 3] and (again.reused, again.ran) == (2, 1)
    fresh = Evaluations(manifest=Manifest(path))  # without reuse: run again
    fresh.map(sim, [{"x": 1}])
    assert calls == [1, 2, 3, 1]


@pytest.mark.parametrize("command", [
    ["study", "scenarios/study/ci-study.toml"],
    ["calibrate", "plant_server/data/thesis_tables.toml#table_3_2", "--out", "never-written.toml"],
])
def test_a_bad_executor_is_a_usage_error_before_anything_runs(command, capsys, tmp_path):
    from plant_server import cli
    root = Path(__file__).resolve().parents[3]
    args = [a if not a.startswith(("scenarios", "plant_server")) else str(root / a) for a in command]
    args = [str(tmp_path / a) if a == "never-written.toml" else a for a in args]
    assert cli.main([*args, "--executor", "dask://no-port", "--quiet"]) == 2
    assert "expected dask://HOST:PORT" in capsys.readouterr().err
    assert not (tmp_path / "never-written.toml").exists()
