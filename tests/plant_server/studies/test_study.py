"""plant-server study: the CI-sized study (scenarios/study/ci-study.toml) run for real over
TCP, two at a time, plus a broken and an invalid case that must be reported, not fatal;
every default controller beating passive on each case it is made for (at 250 km/h here, at
200 and 300 km/h in a slow test: scenarios/study/ci-study-speeds.toml); the expansion of a
study file; the sign convention of the std reduction."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from plant_server.studies.table import COLUMNS, add_reductions, update_doc
from plant_server.studies.cases import load_study
from tests.plant_server.studies.study_kit import run_study

pytestmark = pytest.mark.processes

ROOT = Path(__file__).resolve().parents[3]
CI_SPEEDS = ROOT / "scenarios" / "study" / "ci-study-speeds.toml"
THESIS_STUDY = ROOT / "scenarios" / "study" / "thesis-study.toml"

# every shipped controller but passive, default parameters, on the cases it is made for: the
# 2-mass model with an ideal force (at the frame; pid-ideal at the head) and the 3-mass model
# through the air spring (the frame controllers; pid-ideal acts at the head)
FRAME_CASES = (("thesis-2mass", "frame"), ("thesis-3mass", "air-spring"))
MADE_FOR = {"pd": FRAME_CASES, "inertia": FRAME_CASES, "lqr": FRAME_CASES, "lqr-tv": FRAME_CASES,
            "lqr-actuator": FRAME_CASES, "pid-ideal": (("thesis-2mass", "head"),)}


def controller_rows(speed: int) -> set[str]:
    return {f"{c}_{m}_{a}_{speed}" for c, cases in MADE_FOR.items() for m, a in cases}


def passive_rows(speed: int) -> set[str]:
    return {f"passive_thesis-2mass_frame_{speed}", f"passive_thesis-3mass_air-spring_{speed}"}


CONTROLLER_ROWS = controller_rows(250)


def assert_each_beats_passive(rows: dict, names: set[str]) -> None:
    """Lower std than the passive run of the same model, speed and actuator, and no more loss."""
    for name in names:
        r = rows[name]
        ref = rows[r["reference"]]
        assert r["status"] == "ok" and ref["controller"] == "passive", r
        assert float(r["std_N"]) < float(ref["std_N"]) and float(r["std_reduction_pct"]) > 0.0, r
        assert float(r["loss_pct"]) <= float(ref["loss_pct"]), r


def test_the_ci_study_writes_one_table_with_the_columns(ci_study_run):
    proc = ci_study_run["proc"]
    assert proc.returncode == 1, proc.stderr  # some case failed: reported, exit 1, not a crash
    assert "Traceback" not in proc.stderr
    header = ci_study_run["header"].strip().split(",")
    assert header == [c for _, c, _, _ in COLUMNS]
    for needed in ("scenario", "controller", "speed_kmh", "model", "actuator", "status", "std_N", "max_N", "min_N",
                   "loss_pct", "head_pp_mm", "control_rms_N", "std_reduction_pct"):
        assert needed in header
    rows = ci_study_run["rows"]
    assert set(rows) == {*passive_rows(250), "broken", "invalid", *CONTROLLER_ROWS}
    for name in ("passive_thesis-2mass_frame_250", "pd_thesis-2mass_frame_250"):
        r = rows[name]
        assert r["status"] == "ok", r
        assert r["speed_kmh"] == "250.0" and r["model"] == "thesis-2mass" and r["actuator"] == "frame"
        for key in ("std_N", "max_N", "min_N", "loss_pct", "head_pp_mm", "control_rms_N", "std_unfiltered_N",
                    "frame_pp_mm", "head_std_mm", "control_peak_N"):
            assert math.isfinite(float(r[key])), key
        assert float(r["min_N"]) < float(r["mean_N"]) < float(r["max_N"])
        assert (ci_study_run["runs"] / name / "trace.csv").exists()
    assert float(rows["passive_thesis-2mass_frame_250"]["control_rms_N"]) == 0.0
    pd = rows["pd_thesis-2mass_frame_250"]
    assert float(pd["control_rms_N"]) > 0.0 and float(pd["control_peak_N"]) >= float(pd["control_rms_N"])
    assert 0.0 <= float(pd["control_above_filter_pct"]) <= 100.0
    # the passive reference reduces nothing against itself, filtered or not
    ref = rows["passive_thesis-2mass_frame_250"]
    assert float(ref["std_unfiltered_reduction_pct"]) == 0.0 and float(ref["head_pp_reduction_pct"]) == 0.0
    md = (ci_study_run["out"] / "table.md").read_text()
    assert "| scenario | controller | speed [km/h] |" in md and "std red. [%]" in md
    assert list(ci_study_run["out"].glob("*.png"))  # spectra / control force / reduction figures
    print(f"study wall time {ci_study_run['wall']:.1f} s")


def assert_ideal_pid_lowers_the_head(rows: dict, speed: int) -> None:
    """pid-ideal, the thesis's upper reference, lowers the head's peak-to-peak displacement as
    the thesis's did, and its unfiltered std reduction is reported and positive."""
    r = rows[f"pid-ideal_thesis-2mass_head_{speed}"]
    ref = rows[r["reference"]]
    assert float(r["head_pp_mm"]) < float(ref["head_pp_mm"]) and float(r["head_pp_reduction_pct"]) > 0.0, r
    assert float(r["std_unfiltered_reduction_pct"]) > 0.0, r


def test_every_default_controller_beats_passive_at_250(ci_study_run):
    """Each a separate controller-client process over TCP, with its default parameters."""
    assert_each_beats_passive(ci_study_run["rows"], CONTROLLER_ROWS)
    assert_ideal_pid_lowers_the_head(ci_study_run["rows"], 250)


@pytest.mark.slow
def test_every_default_controller_beats_passive_at_200_and_300(tmp_path):
    """The same claim at two more speeds: about the controllers, not the transport (the 250 km/h
    study runs them as processes over TCP), so they are called in the plant's thread
    (`--transport inline`, which gives the TCP run's results: test_conformance_scenarios.py)."""
    proc = run_study([CI_SPEEDS], tmp_path, "--transport", "inline", "--no-plots")  # figures: ci_study_run's
    assert proc.returncode == 0, proc.stderr
    rows = {r["scenario"]: r for r in csv.DictReader((tmp_path / "out" / "table.csv").open())}
    assert set(rows) == {*passive_rows(200), *passive_rows(300), *controller_rows(200), *controller_rows(300)}
    assert_each_beats_passive(rows, controller_rows(200) | controller_rows(300))
    for speed in (200, 300):
        assert_ideal_pid_lowers_the_head(rows, speed)


def test_reduction_is_against_passive_and_positive_means_less_variation(ci_study_run):
    rows = ci_study_run["rows"]
    p, pd = rows["passive_thesis-2mass_frame_250"], rows["pd_thesis-2mass_frame_250"]
    assert float(p["std_reduction_pct"]) == 0.0 and p["reference"] == p["scenario"]
    expected = 100.0 * (float(p["std_N"]) - float(pd["std_N"])) / float(p["std_N"])
    assert float(pd["std_reduction_pct"]) == pytest.approx(expected, rel=1e-9)
    assert float(pd["std_N"]) < float(p["std_N"]) and float(pd["std_reduction_pct"]) > 0.0
    assert pd["reference"] == p["scenario"]
    lqr = rows["lqr_thesis-2mass_frame_250"]
    assert float(lqr["std_reduction_pct"]) == pytest.approx(
        100.0 * (float(p["std_N"]) - float(lqr["std_N"])) / float(p["std_N"]), rel=1e-9)
    # a worse controller gets a negative reduction
    fake = [dict(scenario="a", controller="passive", model="m", speed=250.0, actuator="frame", catenary="c",
                 status="ok", std=10.0),
            dict(scenario="b", controller="bad", model="m", speed=250.0, actuator="air-spring", catenary="c",
                 status="ok", std=12.5),
            dict(scenario="c", controller="bad", model="m", speed=300.0, actuator="frame", catenary="c",
                 status="ok", std=1.0)]
    fake.append(dict(scenario="d", controller="runaway", model="m", speed=250.0, actuator="frame", catenary="c",
                     status="ok", std=0.0, loss_pct=100.0))
    add_reductions(fake)
    assert fake[1]["std_reduction_pct"] == pytest.approx(-25.0) and fake[1]["reference"] == "a"
    assert fake[2]["std_reduction_pct"] is None and fake[2]["reference"] is None  # no passive at 300 km/h
    # std 0 because the head left the wire is no +100 %
    assert fake[3]["status"] == "lost-contact" and fake[3]["std_reduction_pct"] is None


def test_broken_and_invalid_cases_are_reported_not_fatal(ci_study_run):
    rows = ci_study_run["rows"]
    broken, invalid = rows["broken"], rows["invalid"]
    assert broken["status"] == "failed" and "no-such-controller" in broken["error"]
    assert broken["std_N"] == "" and broken["std_reduction_pct"] == ""
    assert invalid["status"] == "invalid" and "bogus_key" in invalid["error"]
    md = (ci_study_run["out"] / "table.md").read_text()
    assert "**failed**" in md and "**invalid**" in md and "no-such-controller" in md
    doc = ci_study_run["doc"].read_text()
    assert doc.startswith("# My study\n\nprose before\n") and doc.rstrip().endswith("prose after")
    assert "old" not in doc and "| scenario |" in doc and doc.count("<!-- study:begin -->") == 1


def test_a_study_file_expands_into_its_cartesian_product(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text('[run]\nduration = 1.0\n[plant]\ncatenary = "analytic"\n[controller]\nname = "pd"\n'
                    '[controller.params]\nkp = 1.0\n')
    study = tmp_path / "s.toml"
    study.write_text('[study]\nbase = "base.toml"\n[study.set]\n"run.dt" = 0.002\n'
                     '[study.params.pd]\nkd = 50.0\n'
                     '[[study.case]]\ncontroller = ["pd"]\nmodel = ["thesis-2mass", "thesis-3mass"]\n'
                     'speed = [200.0, 300.0]\nactuator = ["frame", "air-spring"]\n'
                     '[[study.case]]\ncontroller = "passive"\nmodel = "thesis-2mass"\nspeed = 200.0\n'
                     'actuator = "frame"\n')
    s = load_study([study])
    names = [c.name for c in s.cases]
    assert len(names) == len(set(names)) == 8 + 1 + 3  # 8 pd, 1 passive, 3 passive references added
    pd = next(c for c in s.cases if c.name == "pd_thesis-3mass_air-spring_300")
    assert pd.raw["controller"] == {"name": "pd", "params": {"kd": 50.0}}  # the base's params are replaced
    assert pd.raw["run"]["dt"] == 0.002 and pd.raw["plant"]["speed"] == 300.0 and not pd.invalid
    added = [c for c in s.cases if c.added]
    assert {(c.model, c.speed) for c in added} == {("thesis-3mass", 200.0), ("thesis-2mass", 300.0),
                                                  ("thesis-3mass", 300.0)}
    assert all(c.controller == "passive" and c.raw["controller"]["params"] == {} for c in added)
    only = load_study([study], only="pd_thesis-2mass_*_300")
    assert sorted(c.name for c in only.cases) == ["passive_thesis-2mass_frame_300", "pd_thesis-2mass_air-spring_300",
                                                 "pd_thesis-2mass_frame_300"]
    with_set = load_study([study], sets=["run.duration=0.5"])
    assert all(c.raw["run"]["duration"] == 0.5 for c in with_set.cases)
    study.write_text('[study]\nbogus = 1\n[[study.case]]\nmodel = "x"\n')
    from plant_server.config.errors import ScenarioError
    with pytest.raises(ScenarioError) as err:
        load_study([study])
    assert "study.bogus" in str(err.value) and "controller" in str(err.value)


def test_a_study_of_more_cases_than_it_can_run_is_refused_before_any_is_built(tmp_path):
    """10^6 cases once took ~2 min and 2.4 GB before the first run; the count comes first now."""
    from plant_server.config.errors import ScenarioError
    from plant_server.studies.cases import MAX_CASES
    study = tmp_path / "huge.toml"
    speeds = [float(v) for v in range(150, 350)]
    study.write_text(f'[study]\n[[study.case]]\ncontroller = ["pd", "lqr"]\nspeed = {speeds}\n'
                     f'sweep = {{ kp = {[float(v) for v in range(1, 2501)]} }}\n')
    with pytest.raises(ScenarioError) as err:
        load_study([study])
    assert f"study.case[0]: 1,000,000 cases so far, more than a study runs ({MAX_CASES:,}" in str(err.value)
    study.write_text(f'[study]\n[[study.case]]\ncontroller = ["pd", "lqr"]\nspeed = {speeds[:5]}\n')
    assert len([c for c in load_study([study]).cases if not c.added]) == 10


def test_the_thesis_study_expands():
    s = load_study([THESIS_STUDY])
    assert not [c for c in s.cases if c.invalid]
    ctl = {c.controller for c in s.cases}
    assert {"passive", "pid-ideal", "inertia", "lqr", "lqr-tv", "lqr-actuator"} <= ctl
    assert {c.model for c in s.cases} == {"thesis-2mass", "thesis-3mass"}
    assert {c.speed for c in s.cases} == {200.0, 250.0, 300.0}
    assert {"frame", "head", "air-spring"} <= {c.actuator for c in s.cases}
    # every case but the like-with-like comparison runs its controller's defaults
    assert all(c.raw["controller"]["params"] == {} for c in s.cases if c.variant != "ideal-weight")
    # two designs of lqr through the air spring on the 3-mass model: told apart by the case name
    same = [c for c in s.cases if c.variant == "ideal-weight"]
    assert len(same) == 6 and all(c.raw["controller"]["params"] == {"r": 0.03} for c in same)
    from plant_server.studies.plots import controller_colors
    rows = [{"controller": c.controller, "variant": c.variant} for c in s.cases]
    colors = controller_colors(rows)
    assert "ideal-weight lqr" in colors and colors["ideal-weight lqr"] != colors["lqr"]


def test_update_doc_appends_when_there_are_no_markers(tmp_path):
    doc = tmp_path / "d.md"
    update_doc(doc, "table 1")
    update_doc(doc, "table 2")
    text = doc.read_text()
    assert "table 2" in text and "table 1" not in text and text.count("<!-- study:end -->") == 1


def test_a_scheduled_swap_is_an_ab_case_with_one_std_per_controller(tmp_path):
    """scenarios/ci/swap.toml as a study case: its row gives the std of each segment."""
    out, runs = tmp_path / "out", tmp_path / "runs"
    proc = subprocess.run([sys.executable, "-m", "plant_server", "study", str(ROOT / "scenarios" / "ci" / "swap.toml"),
                           "--out", str(out), "--runs", str(runs), "--transport", "memory", "--no-plots"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    (row,) = [r for r in csv.DictReader((out / "table.csv").open()) if r["scenario"] == "swap"]
    summary = json.loads((runs / "swap" / "summary.json").read_text())
    stds = [g["contact_force"]["std"] for g in summary["segments"]]
    assert row["segments_std_N"] == f"passive {stds[0]:.2f} → pd {stds[1]:.2f}"
    assert "std per controller [N]" in (out / "table.md").read_text()
