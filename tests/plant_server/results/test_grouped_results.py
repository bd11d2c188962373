"""Issue #27 item 3: a grouped run's results folder (two pantographs, written by the recorder:
tests/plant_server/grouped_kit.py) through the commands a user runs on it: `plant-server
report` (statistics per pantograph), `plant-server export` (every column, a MATLAB name per
column), and read_folder on a folder whose run wrote no summary."""
import json

import numpy as np
import pytest
import scipy.io

from plant_server.results.export import export_results, variable_name
from plant_server.results.folder import read_folder
from plant_server.results.trace import read_trace
from tests.plant_server.grouped_kit import GROUPS, write_grouped_run

pytestmark = pytest.mark.processes


@pytest.fixture
def grouped(tmp_path):
    return write_grouped_run(tmp_path / "run")


def test_report_prints_and_writes_the_statistics_of_each_pantograph(grouped, run_cli):
    r = run_cli("plant_server", "report", str(grouped), "--no-plots")
    assert r.returncode == 0, r.stderr
    summary = json.loads((grouped / "summary.json").read_text())
    assert set(summary["pantographs"]) == set(GROUPS) and summary["complete"] is True
    lines = r.stdout.splitlines()
    for g in GROUPS:
        cf = summary["pantographs"][g]["contact_force"]
        at = lines.index(f"pantograph {g}:")
        assert lines[at + 1].startswith(f"  contact force: mean {cf['mean']:.1f} N  std {cf['std']:.1f} N")
        assert f"loss {cf['loss_pct']:.2f} %" in lines[at + 1]
        assert lines[at + 2].startswith("  uplift of the contact wire at the support: max ")
    # the segments name their pantograph
    assert any(ln.lstrip().startswith("trail: lqr") for ln in lines), r.stdout
    assert "Traceback" not in r.stderr


def test_export_writes_every_grouped_column_under_a_matlab_name(grouped, tmp_path):
    trace = read_trace(grouped / "trace.csv")
    assert "lead.contact_force" in trace.names and "u_trail.force" in trace.names
    m = scipy.io.loadmat(export_results(grouped, "mat"))
    f = np.load(export_results(grouped, "npz", tmp_path / "run.npz"))
    units = json.loads(str(f["units"]))
    for name in trace.names:
        var = variable_name(name)
        assert "." not in var
        if name == "controller":
            assert [c[0] for c in m[var][:, 0]] == list(trace[name])
            continue
        assert np.array_equal(m[var][:, 0], trace[name]) and np.array_equal(f[var], trace[name]), name
        assert units[var] == trace.units[name]
    assert variable_name("lead.contact_force") == "lead_contact_force" and variable_name("u_trail.force") == \
        "u_trail_force"
    assert m["units"][0, 0]["trail_contact_force"][0] == "N"


def test_two_columns_that_would_be_one_variable_are_refused(tmp_path):
    out = tmp_path / "clash"
    out.mkdir()
    (out / "trace.csv").write_text("k,t [s],lead.x [m],lead_x [m],controller\n0,0.0,1.0,2.0,a\n")
    with pytest.raises(ValueError, match="trace columns lead.x, lead_x would be the same variable"):
        export_results(out, "npz")


def test_a_grouped_folder_without_a_summary_is_analysed_when_read(grouped):
    (grouped / "summary.json").unlink()
    res = read_folder(grouped)
    assert set(res.summary["pantographs"]) == set(GROUPS) and res.summary["complete"] is False
    assert res.summary["notes"][0].startswith("statistics computed from the complete rows")
    std = {g: res.summary["pantographs"][g]["contact_force"]["std"] for g in GROUPS}
    assert f"contact force std lead {std['lead']:.2f} N, trail {std['trail']:.2f} N" in repr(res)
