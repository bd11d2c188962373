"""Issue 23 item 7: every kind of figure pantocosim draws (a quickstart run, a swap run, a lumped
run on a real catenary, a finite-element run, a control study), rendered from real runs and run
through figure_kit: texts inside the figure, one colour per series, legends off the data, y-limits
following the evaluation window. The kit checks any figure; new figures get the same test by
saving them inside `checked_figures`."""
import json

import pytest

import pantocosim
from tests.kit import ROOT
from tests.plant_server.figure_kit import checked_figures, figure_problems
from plant_server.results.plots import figure
from plant_server.results.report import build_report

pytestmark = pytest.mark.processes  # real runs: the trace writer is a process of its own

SC = ROOT / "scenarios"

RUNS = {  # name: (scenario, overrides): short runs, each with a window that leaves something out
    "quickstart": (SC / "quickstart.toml", {}),
    "swap": (SC / "ci" / "swap.toml", {}),
    "lumped-SYT": (SC / "thesis" / "syt15-closed-60N.toml", {"run.distance": 265.0, "analysis.skip_spans": 1}),
    "fe": (SC / "en50318_250.toml", {"run.distance": 240.1, "analysis.skip_spans": 1}),
}


def window_of(summary: dict) -> tuple[float, float]:
    w = summary["window"]
    return w["x_start"], w["x_end"]


@pytest.mark.parametrize("kind", RUNS)
def test_every_run_figure_passes_the_kit(tmp_path, kind):
    scenario, sets = RUNS[kind]
    r = pantocosim.run(scenario, set=sets, out=tmp_path / kind)
    with checked_figures(window=window_of(r.summary)) as checked:
        summary = build_report(r.path)
    assert {"contact_force.png", "spectrum.png", "band_rms.png", "head.png"} <= set(checked.saved)
    assert sorted(checked.saved) == sorted(p.removeprefix("plots/") for p in summary["plots"])
    assert checked.problems == [], "\n".join(checked.problems)
    # The band figure's title names only the bands it draws (a lumped run has no dropper band).
    band_title = " ".join(checked.titles["band_rms.png"])
    drawn = summary["bands"]
    assert ("dropper" in band_title) == ("dropper" in drawn and drawn["dropper"].get("rms") is not None)
    if kind == "swap":  # the swap line is named on the panels it crosses
        assert any("controller swap" in labels for labels in checked.legends["head.png"])


def test_the_fe_contact_force_axis_ignores_the_transient_outside_the_window(tmp_path):
    """The finite-element run's contact force peaks outside the window (the pantograph meets the
    first span): the axis follows the window, leaves that peak out and says so."""
    r = pantocosim.run(RUNS["fe"][0], set=RUNS["fe"][1], out=tmp_path / "fe")
    lo, hi = window_of(r.summary)
    x, f = r.trace["x"], r.trace["contact_force"]
    inside = (x >= lo) & (x <= hi)
    assert f[~inside].max() > f[inside].max() + 20.0  # the case is real: a peak outside, above the window's
    with checked_figures(window=(lo, hi)) as checked:
        build_report(r.path)
    assert checked.problems == [], "\n".join(checked.problems)
    (title, (y_lo, y_hi)), = [(t, y) for t, y in checked.ylims["contact_force.png"].items()
                               if t.startswith("Contact force")]
    assert "fitted to the evaluation window" in title
    assert y_lo <= f[inside].min() and f[inside].max() <= y_hi < f[~inside].max()


def test_the_grouped_run_figures_pass_the_kit_with_a_row_per_pantograph(tmp_path):
    """A run of two pantographs (written by the recorder: tests/plant_server/grouped_kit.py):
    each figure has a row (panel) per pantograph, titled with its name, each drawn from its own
    columns over its own window; the kit checks every one over the track both windows share."""
    from tests.plant_server.grouped_kit import window, write_grouped_run
    out = write_grouped_run(tmp_path / "grouped")
    shared = (max(window(g)[0] for g in ("lead", "trail")), min(window(g)[1] for g in ("lead", "trail")))
    with checked_figures(window=shared) as checked:
        summary = build_report(out)
    assert sorted(checked.saved) == ["band_rms.png", "contact_force.png", "head.png", "spectrum.png"]
    assert sorted(checked.saved) == sorted(p.removeprefix("plots/") for p in summary["plots"])
    assert checked.problems == [], "\n".join(checked.problems)
    for name, per_pantograph in (("contact_force.png", ["Contact force", "Control force"]),
                                 ("head.png", ["Head displacement"]), ("spectrum.png", ["Amplitude spectrum"]),
                                 ("band_rms.png", ["Contact force RMS"])):
        titles = checked.titles[name][1:]  # the first is the figure's context line
        assert titles == [t for g in ("lead", "trail") for t in titles if t.startswith(f"{g}: ")], name
        for g in ("lead", "trail"):
            assert [w for w in per_pantograph if any(t.startswith(f"{g}: {w}") for t in titles)] == per_pantograph
    assert checked.titles["head.png"][0] == "180 km/h · lead pd · trail passive → lqr"  # whose controllers
    loss = {g: summary["pantographs"][g]["contact_force"]["loss_pct"] for g in ("lead", "trail")}
    force_titles = checked.titles["contact_force.png"]
    assert any(t.startswith(f"trail: Contact force - contact loss {loss['trail']:.2f} %") for t in force_titles)
    # the trailing pantograph's controller swap is marked on its panels only
    legends = dict(zip(checked.titles["head.png"][1:], checked.legends["head.png"]))
    assert [any("controller swap" in labels for labels in [legends[t]]) for t in legends] == [False, True]


STUDY = """
[study]
name = "plot-kinds"
baseline = "passive"

[[study.case]]
controller = ["passive", "pd"]
model = "thesis-2mass"
speed = 250.0
actuator = "frame"

[[study.case]]
controller = "pid-ideal"
model = "thesis-2mass"
speed = 250.0
actuator = "head"
params = { kp = 20.0, ki = 200.0 }   # the gains before the trade-off fronts: spikes to draw

[run]
distance = 260.0
dt = 0.001
step_deadline = 30.0

[plant]
catenary = "SYT 15/15"
direction = "closed"

[plant.actuator_params]
bandwidth_hz = inf   # the ideal actuators unfiltered: pid-ideal's old gains chatter, as before the bandwidth

[analysis]
skip_spans = 1
"""


def test_the_study_figures_pass_the_kit(tmp_path, run_cli):
    (tmp_path / "study.toml").write_text(STUDY)
    r = run_cli("plant_server", "study", "study.toml", "--out", "out", "--transport", "inline", "--no-plots",
                "--quiet", "--no-pin", "--jobs", "1", timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    from plant_server.studies.plots import study_figures
    rows = json.loads((tmp_path / "out" / "study.json").read_text())["rows"]
    for row in rows:  # the study's paths are its working directory's; this process draws them again here
        row["results"] = str(tmp_path / row["results"])
    window = window_of(json.loads((tmp_path / rows[0]["results"] / "summary.json").read_text()))
    with checked_figures(window=window) as checked:
        figures = study_figures(rows, tmp_path / "figs")
    assert len(figures) == len(checked.saved) >= 2
    assert checked.problems == [], "\n".join(checked.problems)
    group = next(n for n in checked.saved if n.startswith("group_"))
    titles = " ".join(checked.titles[group])
    assert "ideal actuator" in titles and "air spring" not in titles
    # pid-ideal's spikes reach past the control-force axis; the axis says so, the others stay readable
    assert "a few spikes reach beyond it" in titles


def test_the_kit_finds_each_defect():
    """Each rule fails on a figure that breaks it (the kit can fail)."""
    import numpy as np
    x = np.linspace(0.0, 300.0, 3001)
    y = np.sin(x / 10.0)

    fig, axes = figure(1, 1)
    ax = axes[0, 0]
    ax.set_title("a title far too long for its figure " * 6)
    assert any("reaches outside the figure" in p for p in figure_problems(fig))

    fig, axes = figure(1, 1)
    ax = axes[0, 0]
    ax.plot(x, y, color="tab:orange", label="z_frame")
    ax.axvline(150.0, color="tab:orange", label="controller swap")
    ax.plot(x, 0.5 * y, color="tab:orange", label="z_head")
    problems = figure_problems(fig)
    assert any("share the colour" in p for p in problems) and any("has the colour of the curve" in p for p in problems)

    fig, axes = figure(1, 1)
    ax = axes[0, 0]
    ax.plot(x, y, label="a series with a long legend entry")
    ax.legend(loc="upper right")
    assert any("the legend covers" in p for p in figure_problems(fig))

    fig, axes = figure(1, 1)
    ax = axes[0, 0]
    spiky = y.copy()
    spiky[50] = 40.0  # outside the window [100, 200]
    ax.plot(x, spiky, label="force")
    ax.set_xlabel("position x [m]")
    assert any("stretched" in p for p in figure_problems(fig, window=(100.0, 200.0)))
    ax.set_ylim(-0.2, 0.2)
    assert any("hide the bulk" in p for p in figure_problems(fig, window=(100.0, 200.0)))
