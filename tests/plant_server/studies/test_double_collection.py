"""The double-collection study (scenarios/study/double-collection.toml, docs/double-collection.md)
at CI size: its 300 km/h SYT 15/15 cases with an active trailing pantograph, shortened, run by
`plant-server study` for real, each pantograph's controller its own process over TCP, and the
passive/passive reference of the same layout. What the doc claims, asserted as ranges: the
trailing pantograph rides the leading one's waves (its passive std well above the leading
one's); an active trailing pantograph lowers its own std (the ideal frame force a lot, the air
spring a little) and leaves the leading one within 2 %."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from plant_server.studies.cases import load_study

pytestmark = [pytest.mark.processes]

ROOT = Path(__file__).resolve().parents[3]
STUDY = ROOT / "scenarios" / "study" / "double-collection.toml"
ONLY = "lead-passive-trail-lqr*_300_fe-SYT-15-15"
# the trailing pantograph rides 6 spans from 60 m, 1 skipped at each end: 4 evaluated
SHORT = ("run.distance=390", "analysis.skip_spans=1")
PASSIVE = "passive_thesis-2mass_air-spring_300_fe-SYT-15-15"
AIR = "lead-passive-trail-lqr-actuator_thesis-2mass_air-spring_300_fe-SYT-15-15"
IDEAL = "lead-passive-trail-lqr_thesis-2mass_frame_300_fe-SYT-15-15"


def test_the_study_expands_into_a_controller_per_pantograph_with_a_passive_reference():
    study = load_study([STUDY])
    assert not [c.name for c in study.cases if c.invalid]
    assert len(study.cases) == 40  # 2 catenaries x 2 speeds x (4 air-spring + 3 frame + 3 head)
    by_name = {c.name: c for c in study.cases}
    air = by_name[AIR]
    assert air.raw["controllers"] == {"lead": {"name": "passive", "params": {}},
                                      "trail": {"name": "lqr-actuator", "params": {}}}
    assert "controller" not in air.raw and air.layout == "lead@0 trail@200"
    ref = by_name[PASSIVE]
    assert ref.controller == "passive" and ref.layout == air.layout and not ref.added  # the study's own
    for c in study.cases:  # the trailing pantograph starts at 60 m; each rides 12 whole spans
        run = c.raw["run"]
        span = 65.0 if c.catenary == "fe:SYT 15/15" else 60.0
        assert run["x0"] - 200.0 == 60.0
        for start in (run["x0"], run["x0"] - 200.0):
            assert math.floor((start + run["distance"]) / span) - math.ceil(start / span) == 12, (c.name, start)


def test_without_its_passive_case_the_study_adds_the_reference_of_the_same_layout(tmp_path):
    text = STUDY.read_text().replace('{ lead = "passive", trail = "passive" }, ', "")
    path = tmp_path / "no-passive.toml"
    path.write_text(text)
    study = load_study([path], only=ONLY)
    refs = [c for c in study.cases if c.added]
    assert [c.name for c in refs] == ["passive_thesis-2mass_air-spring_300_fe-SYT-15-15"]
    ref = refs[0]
    # the baseline in each group, as the case runs: a process per pantograph
    assert ref.raw["controllers"] == {"lead": {"name": "passive", "params": {}},
                                      "trail": {"name": "passive", "params": {}}}
    assert "controller" not in ref.raw and ref.controller == "passive"
    assert ref.layout == "lead@0 trail@200" and ref.invalid is None


@pytest.mark.slow
def test_an_active_trailing_pantograph_collects_better_and_leaves_the_leading_one_alone(tmp_path):
    out, runs = tmp_path / "out", tmp_path / "runs"
    sets = [a for s in SHORT for a in ("--set", s)]
    proc = subprocess.run([sys.executable, "-m", "plant_server", "study", str(STUDY), "--only", ONLY, *sets,
                           "--out", str(out), "--runs", str(runs), "--jobs", "2", "--no-plots", "--quiet"],
                          capture_output=True, text=True, timeout=900, cwd=tmp_path, env=dict(os.environ))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = {r["scenario"]: r for r in json.loads((out / "study.json").read_text())["rows"]}
    assert set(rows) == {PASSIVE, AIR, IDEAL} and all(r["status"] == "ok" for r in rows.values())

    for name in (AIR, IDEAL):  # each pantograph's controller its own process, over TCP
        events = [json.loads(line) for line in (runs / name / "events.jsonl").read_text().splitlines()]
        connected = {e["group"]: e for e in events if e["event"] == "connected" and e.get("role") == "controller"}
        assert set(connected) == {"lead", "trail"} and all("tcp 127.0.0.1:" in e["peer"] for e in connected.values())
        assert connected["lead"]["peer"] != connected["trail"]["peer"]
        assert rows[name]["reference"] == PASSIVE

    p = rows[PASSIVE]
    assert p["trail.std"] > 1.3 * p["lead.std"]  # the trailing one rides the leading one's waves
    assert p["trail.min"] < p["lead.min"]
    for name, (lo, hi) in ((IDEAL, (3.0, 50.0)), (AIR, (0.5, 20.0))):
        r = rows[name]
        assert lo < r["trail.std_reduction_pct"] < hi, (name, r["trail.std_reduction_pct"])
        assert not r["flags"] or "MEAN" not in r["flags"].split(), (name, r.get("mean_reasons"))  # at passive's mean
        assert abs(r["lead.std"] - p["lead.std"]) < 0.02 * p["lead.std"], name  # the leading one: within 2 %
    assert rows[IDEAL]["trail.std_reduction_pct"] > rows[AIR]["trail.std_reduction_pct"]  # the air spring's 3 Hz valve binds
