"""The notebook API (pantocosim/): the worked example of docs/python-api.md run as written,
on the thesis scenario; load_results of a crashed folder; the recording frame by frame."""
import json
import re
import shutil

import numpy as np
import pytest

import pantocosim
from tests.kit import ROOT
from plant_server.results.trace import read_trace
from plant_server.config.errors import ScenarioError
from protocol.messages import Control, State, Welcome

pytestmark = pytest.mark.processes

DOC = ROOT / "docs" / "python-api.md"
PD = ROOT / "scenarios" / "pd.toml"


def doc_example() -> str:
    text = DOC.read_text()
    marker = text.index("tests/pantocosim/test_python_api.py")
    return re.search(r"```python\n(.*?)```", text[marker:], re.S).group(1)


def test_the_documented_speed_sweep_runs_as_written(tmp_path, monkeypatch):
    import matplotlib
    matplotlib.use("Agg")
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    code = doc_example()
    assert len([line for line in code.splitlines() if line.strip()]) <= 15  # "a dozen lines"
    env: dict = {}
    exec(compile(code, str(DOC), "exec"), env)
    assert (tmp_path / "sweep.png").stat().st_size > 10_000
    runs, std = env["runs"], env["std"]
    for v, r in zip(env["speeds"], runs):
        on_disk = json.loads((tmp_path / f"results/sweep-{v}/summary.json").read_text())
        assert r.summary["contact_force"] == on_disk["contact_force"] and r.ok
        assert r.meta["scenario"]["plant"]["speed"] == v
        # The arrays are the file's columns, bit for bit.
        t = read_trace(tmp_path / f"results/sweep-{v}/trace.csv", columns=["contact_force"])
        assert np.array_equal(r.trace["contact_force"], t["contact_force"])
    assert runs[0].trace.units["contact_force"] == "N" and runs[0].trace.units["x"] == "m"
    assert len(set(std)) == 3 and all(s > 0 for s in std)  # three different runs, not one thrice


def test_run_takes_a_dict_and_overrides(tmp_path):
    import tomllib
    raw = tomllib.loads(PD.read_text())
    r = pantocosim.run(raw, set={"run.duration": 0.5, "controller.params.kp": 1500.0}, out=tmp_path / "d",
                       name="pd-dict")
    assert r.ok and r.trace.n_rows == 500 and r.path == tmp_path / "d"
    assert r.meta["scenario"]["controller"]["params"]["kp"] == 1500.0
    assert set(r.trace["controller"]) == {"pd"}
    assert any(e["event"] == "connected" for e in r.events)
    with pytest.raises(ScenarioError, match="plant.speed"):
        pantocosim.run(raw, set={"plant.speed": -3}, out=tmp_path / "bad")


def test_a_missing_controller_file_is_a_scenario_problem_before_the_run(tmp_path):
    sets = {"run.duration": 0.5, "controller.name": "examples/no_such_file.py:Nope"}
    with pytest.raises(ScenarioError, match="controller.name: .*no_such_file.py"):
        pantocosim.run(PD, set=sets, out=tmp_path / "f")
    assert not (tmp_path / "f").exists()


def test_a_failed_run_raises_with_its_result_or_returns_it(tmp_path):
    bad = tmp_path / "boom.py"
    bad.write_text("class Boom:\n    def __init__(self, **gains):\n        pass\n    def reset(self, welcome):\n        raise RuntimeError('no gains for you')\n"
                   "    def __call__(self, k, y):\n        return [0.0]\n")
    sets = {"run.duration": 0.5, "controller.name": f"{bad}:Boom"}
    with pytest.raises(pantocosim.RunError) as err:  # at once, not after run.connect_timeout
        pantocosim.run(PD, set=sets, out=tmp_path / "f")
    # in the controller's own words, whether the plant heard its ERROR first or the thread's exception
    assert not err.value.result.ok and "no gains for you" in err.value.result.error


def test_load_results_of_a_crashed_folder_computes_its_statistics_in_memory(tmp_path):
    r = pantocosim.run(PD, set={"run.duration": 1.0}, out=tmp_path / "whole")
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    shutil.copy(r.path / "run.json", crashed)
    rows = (r.path / "trace.csv").read_text().splitlines(keepends=True)
    (crashed / "trace.csv").write_text("".join(rows[:601]) + rows[601][:17])  # a row cut mid-write
    events = (r.path / "events.jsonl").read_text()
    (crashed / "events.jsonl").write_text(events + '{"event": "cut')
    c = pantocosim.load_results(crashed)
    assert c.trace.n_rows == 600 and c.trace.truncated and not c.ok
    assert c.summary["contact_force"]["n"] > 0 and "computed from the complete rows" in c.summary["notes"][0]
    assert len(c.events) == events.count("\n")
    assert not (crashed / "summary.json").exists()  # reading writes nothing
    with pytest.raises(FileNotFoundError, match="no trace.csv"):
        pantocosim.load_results(tmp_path)


def test_the_recording_frame_by_frame(tmp_path):
    r = pantocosim.run(PD, set={"run.duration": 0.2}, out=tmp_path / "rec")
    frames = list(pantocosim.load_recording(r.path))
    assert pantocosim.load_recording(r.path / "recording.msgpack").header["dt"] == 0.001
    assert any(isinstance(f.message, Welcome) and f.k is None for f in frames)
    states = {f.k: f.message.y for f in frames if f.direction == "tx" and isinstance(f.message, State)}
    controls = {f.k: f.message.u for f in frames if f.direction == "rx" and isinstance(f.message, Control)}
    assert sorted(states) == sorted(controls) == list(range(200))
    assert controls[199][0] == r.trace["u_force"][199]


def test_to_pandas_when_pandas_is_installed(tmp_path):
    pd = pytest.importorskip("pandas")
    r = pantocosim.run(PD, set={"run.duration": 0.1}, out=tmp_path / "p")
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == 100
    assert df.attrs["units"]["contact_force"] == "N" and list(df.columns) == list(r.trace.names)
