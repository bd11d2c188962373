"""Trade-off fronts (studies/fronts.py) and the lumped-vs-FE table (studies/compare.py): a
study file's sweep expands into one case per point; a real short sweep of lqr's effort weight
gives a front whose effort falls monotonically as r rises (and its figure and table); the rule
that picks a point on a front, and the side-by-side table, on rows computed by hand."""

import csv
import os
import subprocess
import sys

import pytest

from plant_server.config.errors import ScenarioError
from plant_server.studies.cases import load_study
from plant_server.studies.compare import lumped_vs_fe_table
from plant_server.studies.fronts import front_best, front_choice, front_points, fronts_table

SWEEP = """
[study]
name = "sweep"
[[study.case]]
controller = "lqr"
model = "thesis-2mass"
speed = 250.0
actuator = "frame"
sweep = { r = [0.03, 0.1, 0.3] }
[run]
distance = 260.0
dt = 0.001
[plant]
catenary = "SYT 15/15"
[analysis]
skip_spans = 1
[output]
plots = false
"""


def test_a_sweep_expands_into_one_case_per_point(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SWEEP.replace("sweep = { r = [0.03, 0.1, 0.3] }", "sweep = { kp = [1.0, 2.0], ki = [10.0, 20.0] }"))
    study = load_study([f])
    pts = [c for c in study.cases if c.sweep]
    assert [c.sweep for c in pts] == [{"kp": 1.0, "ki": 10.0}, {"kp": 2.0, "ki": 20.0}]
    assert [c.raw["controller"]["params"] for c in pts] == [{"kp": 1.0, "ki": 10.0}, {"kp": 2.0, "ki": 20.0}]
    assert pts[0].name == "sweep-kp1-ki10_lqr_thesis-2mass_frame_250"
    assert any(c.controller == "passive" and c.added for c in study.cases)  # the reference is added


@pytest.mark.parametrize("sweep, words", [("{ kp = [1.0, 2.0], ki = [10.0] }", "one length"),
                                          ("{ r = [] }", "non-empty list"), ("[1, 2]", "expected a table")])
def test_a_bad_sweep_says_what_is_wrong(tmp_path, sweep, words):
    f = tmp_path / "s.toml"
    f.write_text(SWEEP.replace("{ r = [0.03, 0.1, 0.3] }", sweep))
    with pytest.raises(ScenarioError, match=words):
        load_study([f])


@pytest.mark.processes
def test_a_real_sweep_gives_a_monotone_effort_front(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SWEEP)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "plant_server", "study", str(f), "--out", str(out), "--runs",
                           str(tmp_path / "runs"), "--transport", "inline", "--quiet"], capture_output=True,
                          text=True, timeout=900, cwd=tmp_path, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    rows = [r for r in csv.DictReader((out / "table.csv").open()) if r["sweep"]]
    assert [r["sweep"] for r in rows] == ["r=0.03", "r=0.1", "r=0.3"]
    effort = [float(r["control_rms_N"]) for r in rows]
    assert effort[0] > effort[1] > effort[2] > 0.0  # more weight on the effort, less effort
    for r in rows:
        assert 0.0 <= float(r["control_above_filter_pct"]) <= 100.0 and float(r["control_peak_N"]) >= float(r["control_rms_N"])
    assert list(out.glob("front_lqr_thesis-2mass_frame_*.png"))
    md = (out / "table.md").read_text()
    assert "### Trade-off fronts" in md and "rule's pick" in md


def point(rms, red, peak=None, hf=0.0, name=""):
    return {"control_rms": rms, "std_reduction_pct": red, "control_peak": peak if peak is not None else 2 * rms,
            "control_hf_pct": hf, "sweep_text": name}


def test_the_rule_picks_the_knee_inside_the_range():
    # reduction gained per doubling of u RMS: 4, 4, 0.5 (< 1: the knee is the third point)
    pts = [point(10, 2.0, name="a"), point(20, 6.0, name="b"), point(40, 10.0, name="c"), point(80, 10.5, name="d")]
    assert front_choice(pts, 2000.0)["sweep_text"] == "c"
    # the range binds: peaks above 0.7 x 100 N are not admissible
    assert front_choice(pts, 100.0)["sweep_text"] == "b"  # peak 40 <= 70 < 80
    # too much force above the filter is not admissible either
    pts[2]["control_hf_pct"] = 35.0
    assert front_choice(pts[:3], 2000.0)["sweep_text"] == "b"
    assert front_choice([point(10, 1.0, peak=5000.0)], 2000.0) is None


def test_the_best_inside_the_range_and_one_front_per_swept_parameter():
    """The table's "best inside the range": the largest std reduction among the admissible points
    (what a controller reaches at the actuator's limit); two sweeps of one controller (pid-ideal's
    kp/ki and its kz) are two fronts, not one line through both."""
    pts = [point(10, 2.0, name="a"), point(20, 6.0, name="b"), point(40, 12.0, name="c"), point(80, 9.0, name="d")]
    assert front_best(pts, 2000.0)["sweep_text"] == "c"
    assert front_best(pts, 100.0)["sweep_text"] == "b"  # c's peak 80 N is beyond 0.7 x 100 N
    assert front_best([point(10, 1.0, peak=5000.0)], 2000.0) is None

    def row(sweep, rms, red):
        return {"status": "ok", "controller": "pid-ideal", "model": "m", "catenary": "c", "actuator": "head",
                "speed": 250.0, "sweep": sweep, "sweep_text": " ".join(f"{k}={v:g}" for k, v in sweep.items()),
                "std_reduction_pct": red, "control_rms": rms, "control_peak": 2 * rms, "control_hf_pct": 0.0}
    rows = [row({"kp": 0.1, "ki": 2.0}, 10, 5.0), row({"kp": 1.0, "ki": 20.0}, 20, 3.0),
            row({"kz": 0.0}, 10, 5.0), row({"kz": 2000.0}, 12, 9.0)]
    fronts = front_points(rows)
    assert sorted(k[4] for k in fronts) == ["ki, kp", "kz"] and all(len(v) == 2 for v in fronts.values())
    table = fronts_table(rows)
    assert "| ki, kp 2 pts | kp=0.1 ki=2 |" in table and "| kz 2 pts | kz=2000 |" in table


def test_lumped_and_fe_side_by_side():
    def row(cat, ctl, red, rms):
        return {"status": "ok", "controller": ctl, "model": "thesis-2mass", "actuator": "frame", "speed": 250.0,
                "catenary": cat, "std": 10.0, "std_reduction_pct": red, "std_unfiltered_reduction_pct": red - 1,
                "head_pp_reduction_pct": 5.0, "control_rms": rms}
    rows = [row("SYT 15/15", "passive", 0.0, 0.0), row("fe:SYT 15/15", "passive", 0.0, 0.0),
            row("SYT 15/15", "lqr", 9.3, 12.9), row("fe:SYT 15/15", "lqr", 43.7, 33.3)]
    table = lumped_vs_fe_table(rows)
    lines = table.splitlines()
    assert len(lines) == 3 and "lumped / FE" in lines[0]
    assert "| lqr | thesis-2mass | frame | 250 | SYT 15/15 |" in lines[2] and "+9.3 / +43.7" in lines[2]
    assert lumped_vs_fe_table(rows[:3]) == ""  # nothing run on both
