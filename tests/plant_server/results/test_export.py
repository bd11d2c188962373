"""plant-server export: a results folder as .mat (read back with scipy.io.loadmat, as MATLAB
would see it) and .npz; every column exact, the units, summary and scenario beside them."""
import json

import numpy as np
import pytest
import scipy.io

from tests.kit import ROOT
from plant_server.config.scenario import load_scenario
from plant_server.launch import run_scenario
from plant_server.results.export import export_results, variable_name
from plant_server.results.trace import read_trace

pytestmark = pytest.mark.processes


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    sc = load_scenario(ROOT / "scenarios" / "pd.toml", ["run.duration=1.0"])
    res = run_scenario(sc, out_dir=tmp_path_factory.mktemp("export") / "pd", transport="memory", plots=False,
                       pin=False)
    assert res.ok
    return res.out_dir


def test_mat_holds_every_column_exactly_with_units_summary_and_scenario(run_dir, run_cli):
    out = run_cli("plant_server", "export", str(run_dir), "--format", "mat")
    assert out.returncode == 0, out.stderr
    assert str(run_dir / "trace.mat") in out.stdout
    m = scipy.io.loadmat(run_dir / "trace.mat")
    trace = read_trace(run_dir / "trace.csv")
    for name in trace.names:
        if name == "controller":
            assert [c[0] for c in m[name][:, 0]] == list(trace[name])
        else:
            assert m[name].shape == (trace.n_rows, 1)
            assert np.array_equal(m[name][:, 0], trace[name]), name
    assert {"contact_force", "z_head", "u_force", "k", "t"} <= set(m)
    units = m["units"][0, 0]
    assert units["contact_force"][0] == "N" and units["z_head"][0] == "m" and units["t"][0] == "s"
    assert json.loads(m["summary"][0]) == json.loads((run_dir / "summary.json").read_text())
    assert json.loads(m["scenario"][0]) == json.loads((run_dir / "run.json").read_text())["scenario"]


def test_npz_holds_the_same(run_dir, tmp_path):
    path = export_results(run_dir, "npz", tmp_path / "pd.data")  # the name given is the name written
    assert path == tmp_path / "pd.data"
    f = np.load(path)  # no pickles: everything is numbers or text
    trace = read_trace(run_dir / "trace.csv")
    for name in trace.names:
        assert np.array_equal(f[name], trace[name]), name
    assert json.loads(str(f["units"]))["u_force"] == "N"
    assert json.loads(str(f["summary"]))["contact_force"] == json.loads((run_dir / "summary.json").read_text())[
        "contact_force"]
    assert json.loads(str(f["scenario"]))["controller"]["name"] == "pd"


def test_a_crashed_folder_exports_its_complete_rows(run_dir, tmp_path):
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    rows = (run_dir / "trace.csv").read_text().splitlines(keepends=True)
    (crashed / "trace.csv").write_text("".join(rows[:301]) + rows[301][:20])
    (crashed / "run.json").write_text((run_dir / "run.json").read_text())
    m = scipy.io.loadmat(export_results(crashed, "mat"))
    assert m["k"].shape == (300, 1) and m["k"][-1, 0] == 299
    assert json.loads(m["summary"][0])["complete"] is False


def test_bad_input_is_refused_clearly(tmp_path, run_cli):
    out = run_cli("plant_server", "export", str(tmp_path), "--format", "mat")
    assert out.returncode == 2 and "no trace.csv" in out.stderr
    out = run_cli("plant_server", "export", str(tmp_path), "--format", "xls")
    assert out.returncode == 2 and "invalid choice" in out.stderr
    with pytest.raises(ValueError, match="cannot be a MATLAB variable"):
        variable_name("2nd")
    with pytest.raises(ValueError, match="cannot be a MATLAB variable"):
        variable_name("summary")


@pytest.mark.parametrize("fmt", ["mat", "npz"])
def test_a_symlink_planted_at_the_export_name_is_replaced_not_written_through(run_dir, tmp_path, fmt):
    """Someone who can write the results folder plants DIR/trace.<fmt> -> a file of the user's:
    the export replaces the link (a new file in the folder) and the target is untouched."""
    victim = tmp_path / "victim.txt"
    victim.write_text("the user's own file\n")
    link = run_dir / f"trace.{fmt}"
    link.unlink(missing_ok=True)
    link.symlink_to(victim)
    assert export_results(run_dir, fmt) == link
    assert victim.read_text() == "the user's own file\n"
    assert not link.is_symlink() and link.stat().st_size > 1000
    assert not list(run_dir.glob(".trace.*.tmp"))  # no temporary file left
    link.unlink()
