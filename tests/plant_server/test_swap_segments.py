"""A swap run as an A/B experiment: per-controller statistics in summary.json, on the console,
in the plots; a shadow's requested force beside the active one; output.recording and
output.trace_every. The truth for the statistics: scipy's Butterworth filter and numpy over the
trace's rows, computed here, not by the analysis code."""
import json

import numpy as np
import pytest
import scipy.signal as sps

from tests.kit import ROOT
from plant_server.config.scenario import load_scenario
from plant_server.launch import run_scenario
from plant_server.results.trace import read_shadows, read_trace
from plant_server.config.errors import ScenarioError

pytestmark = pytest.mark.processes

SWAP = ROOT / "scenarios" / "ci" / "swap.toml"
SHADOW = ['standby=[{controller = "pd", params = {kp = 2000.0, kd = 100.0}}, '
          '{controller = "pd", name = "pd-soft", params = {kp = 500.0, kd = 50.0}, shadow = true}]']


@pytest.fixture(scope="module")
def swap_run(tmp_path_factory):
    # four peers' threads in this process beside another test's processes (two xdist workers on a
    # loaded machine): a step may wait longer than the default 5 s deadline without anything being wrong
    sc = load_scenario(SWAP, ["run.duration=6.0", "run.step_deadline=60.0", *SHADOW])
    res = run_scenario(sc, out_dir=tmp_path_factory.mktemp("swap") / "run", transport="memory", pin=False)
    assert res.ok, res.error
    return res


def test_each_segment_has_the_runs_statistics_over_its_part_of_the_window(swap_run):
    s = json.loads((swap_run.out_dir / "summary.json").read_text())
    tr = read_trace(swap_run.out_dir / "trace.csv")
    sos = sps.butter(4, 20.0, btype="low", fs=1000.0, output="sos")
    filtered = sps.sosfiltfilt(sos, tr["contact_force"])
    win = s["window"]
    in_window = (tr["x"] >= win["x_start"] - 1e-9) & (tr["x"] <= win["x_end"] + 1e-9)
    assert [(g["name"], g["from_step"], g["to_step"]) for g in s["segments"]] == [("passive", 0, 1499),
                                                                                  ("pd", 1500, 5999)]
    for g in s["segments"]:
        rows = in_window & (tr["controller"] == g["name"])
        want = filtered[rows]
        cf = g["contact_force"]
        assert g["window"]["n"] == cf["n"] == rows.sum()
        assert cf["mean"] == pytest.approx(want.mean(), rel=1e-9) and cf["std"] == pytest.approx(want.std(), rel=1e-9)
        assert cf["max"] == pytest.approx(want.max(), rel=1e-9) and cf["min"] == pytest.approx(want.min(), rel=1e-9)
    # The segments split the window: together they are the run's window.
    assert sum(g["window"]["n"] for g in s["segments"]) == s["contact_force"]["n"]


def test_the_shadow_block_is_its_requested_force_beside_the_active_ones(swap_run):
    s = json.loads((swap_run.out_dir / "summary.json").read_text())
    (sh,) = s["shadows"]
    tr = read_trace(swap_run.out_dir / "trace.csv")
    ks, u = read_shadows(swap_run.out_dir / "shadow.csv")["pd-soft"]
    win = s["window"]
    in_window = (tr["x"] >= win["x_start"] - 1e-9) & (tr["x"] <= win["x_end"] + 1e-9)
    steps = set(tr["k"][in_window].astype(int)) & set(ks)
    req = np.array([u[i, 0] for i, k in enumerate(ks) if k in steps])
    act = np.array([tr["u_force"][int(k)] for k in sorted(steps)])
    block = sh["requested_control"]["force"]
    assert sh["name"] == "pd-soft" and sh["window_steps"] == len(steps) > 0
    assert block["shadow"]["std"] == pytest.approx(req.std(), rel=1e-12)
    assert block["active"]["mean"] == pytest.approx(act.mean(), rel=1e-12)
    assert "not applied" in sh["notes"][0]


def test_run_and_report_print_the_segments(swap_run, run_cli):
    out = run_cli("plant_server", "report", str(swap_run.out_dir), "--no-plots")
    assert out.returncode == 0, out.stderr
    assert "per controller" in out.stdout
    assert "  passive        steps 0–1499" in out.stdout and "  pd             steps 1500–5999" in out.stdout
    assert "shadow pd-soft (not applied) requested force" in out.stdout


def test_plots_mark_the_swap_and_show_the_control_force(swap_run):
    from plant_server.results.plot_marks import run_context
    meta = json.loads((swap_run.out_dir / "run.json").read_text())
    tr = read_trace(swap_run.out_dir / "trace.csv")
    assert run_context(meta, tr) == "swap · 250 km/h · passive → pd"
    assert (swap_run.out_dir / "plots" / "contact_force.png").stat().st_size > 20_000

    from matplotlib.figure import Figure
    from plant_server.results import plots
    captured = {}
    real_save = plots.save_png
    plots.save_png = lambda fig, path, context="": captured.setdefault(path.name, (fig.axes, context)) and str(path)
    try:
        s = json.loads((swap_run.out_dir / "summary.json").read_text())
        plots.plot_contact_force(tr, s, swap_run.out_dir / "x" / "contact_force.png", "ctx")
    finally:
        plots.save_png = real_save
    axes, context = captured["contact_force.png"]
    assert context == "ctx" and len(axes) == 2 and axes[1].get_title() == "Control force"
    swap_x = tr["x"][1500]
    for ax in axes:
        assert any(list(line.get_xdata()) == [swap_x, swap_x] for line in ax.lines)
    assert any(t.get_text().strip() == "pd" for t in axes[0].texts)
    assert isinstance(axes[0].figure, Figure)


def test_no_recording_and_every_nth_row(tmp_path):
    sc = load_scenario(SWAP, ["output.recording=false", "output.trace_every=10"])
    res = run_scenario(sc, out_dir=tmp_path / "thin", transport="memory", pin=False, plots=False)
    assert res.ok
    assert not (tmp_path / "thin" / "recording.msgpack").exists()
    tr = read_trace(tmp_path / "thin" / "trace.csv")
    assert tr.n_rows == 300 and list(tr["k"][:3]) == [0, 10, 20]
    assert any("every 10-th step" in n for n in res.summary["notes"])
    with pytest.raises(ScenarioError, match="output.trace_every: 30 steps.*use trace_every < 25"):
        load_scenario(SWAP, ["output.trace_every=30"])


def test_a_run_without_swap_has_one_segment_equal_to_the_run(tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "ci" / "pd.toml")
    res = run_scenario(sc, out_dir=tmp_path / "pd", transport="memory", pin=False, plots=False)
    (g,) = res.summary["segments"]
    assert g["name"] == "pd" and g["from_step"] == 0 and g["to_step"] == res.summary["n_steps"] - 1
    run_cf = {k: v for k, v in res.summary["contact_force"].items() if k != "filter_hz"}
    assert g["contact_force"] == run_cf and g["window"]["share"] == 1.0
