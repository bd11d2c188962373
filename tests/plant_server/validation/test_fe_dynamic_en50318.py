"""EN 50318 validation of the FE catenary plant: the reference case at 250 and 300 km/h
against the standard's ranges (data/en50318.toml [ranges]), with the standard's processing
(validation/runs.en50318_case: 20 Hz filter, spans 5-6 of 10, contact loss unfiltered, the
uplift at the support from the plant's measurement), the very analysis summary.json gets.

The model's inputs are the reference data as shipped (pre-sag 0: data/en50318.toml says why),
nothing tuned: every one of the 16 quantities is a strict test. A normal `plant-server run`
of the reference scenario must report the same numbers, with the ranges beside them.
"""

from __future__ import annotations

import json

import pytest

from tests.kit import ROOT
from plant_server.analysis.en50318 import QUANTITIES, en50318_check, en50318_ranges
from plant_server.plants.fe import make_fe_plant
from plant_server.validation.runs import en50318_case

pytestmark = pytest.mark.slow

RANGES = en50318_ranges()
KEYS = [q[0] for q in QUANTITIES]


@pytest.fixture(scope="module")
def cases():
    return {v: en50318_case(float(v)) for v in (250, 300)}


def test_the_ranges_are_the_16_quantities_of_the_standard():
    assert sorted(RANGES) == ["250", "300"]
    for v in RANGES.values():
        assert sorted(v) == sorted(KEYS) and all(lo <= hi for lo, hi in v.values())


@pytest.mark.parametrize("speed", [250, 300])
@pytest.mark.parametrize("quantity", KEYS)
def test_en50318_quantity_is_inside_its_range(cases, speed, quantity):
    lo, hi = RANGES[str(speed)][quantity]
    value = cases[speed][quantity]
    assert lo <= value <= hi, f"{quantity} at {speed} km/h = {value:.2f}, range {lo}..{hi}"


@pytest.mark.parametrize("speed", [250, 300])
def test_the_evaluation_window_is_spans_5_and_6_of_10(cases, speed):
    w = cases[speed]["window"]
    assert (w["x_start"], w["x_end"], w["spans"], w["reduced"]) == (240.0, 360.0, 2, False)
    assert cases[speed]["uplift_support_x_m"] == [240.0, 300.0, 360.0]


@pytest.mark.parametrize("speed", [250, 300])
def test_the_run_is_recognised_as_the_reference_case(cases, speed):
    check = cases[speed]["en50318"]
    assert check["reference_case"] and check["differs"] == []
    assert check["inside"] == check["of"] == 8


def test_the_active_set_iteration_always_converged(cases):
    assert all(c["unconverged"] == 0 for c in cases.values())


def analysis_blocks(case: dict) -> dict:
    """A case's numbers as the blocks of summary.json's analysis (what en50318_check reads)."""
    blocks: dict = {"window": case["window"]}
    for key, block, _, _ in QUANTITIES:
        blocks.setdefault(block, {})[key] = case[key]
    return blocks


def test_the_pre_sag_shipped_before_is_not_the_reference_case(cases):
    """0.055 m, a third party's assumption (data/en50318.toml): the check says the run differs.
    The check compares the plant's description with the reference, so the 300 km/h run's own
    analysis with the description of a plant built with that pre-sag is the case (no second
    10-span run); the reference plant's description passes the same check."""
    kw = dict(model="en50318-2mass", catenary="fe:en50318", speed_kmh=300.0, actuator="none")
    result = analysis_blocks(cases[300])
    check = en50318_check(result, make_fe_plant(catenary_params={"presag": 0.055}, **kw).describe(), 20.0, False)
    assert not check["reference_case"] and any("presag" in d for d in check["differs"]), check["differs"]
    assert en50318_check(result, make_fe_plant(**kw).describe(), 20.0, False)["reference_case"]


def test_plant_server_run_reports_every_quantity_with_its_range(cases, run_cli, tmp_path):
    out = tmp_path / "run"
    # connect_timeout: a hang guard; at load 40-50 the spawned controller took over the default 30 s
    proc = run_cli("plant_server", "run", str(ROOT / "scenarios" / "en50318_300.toml"), "--out", str(out),
                   "--no-plots", "--set", "run.connect_timeout=120", timeout=600.0)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    ours = cases[300]
    for key, block, _, _ in QUANTITIES:
        assert summary[block][key] == pytest.approx(ours[key], rel=1e-9, abs=1e-9), key
    assert summary["catenary"]["uplift_at_support_mm"] == pytest.approx(ours["uplift_at_support_mm"], rel=1e-12)
    assert summary["en50318"]["reference_case"] and summary["en50318"]["inside"] == 8
    text = proc.stdout
    assert "EN 50318 at 300 km/h: 8 of 8 inside" in text and "OUT" not in text
    assert "uplift of the contact wire at the support: max" in text
    for label in ("stat_max = mean + 3 std", "actual min", "uplift at the support", "contact loss"):
        assert label in text
