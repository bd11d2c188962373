"""The EN 50318 part of a run's summary: the uplift at the support (analysis/uplift.py) on
synthetic signals, and the check against the standard's ranges (analysis/en50318.py) on the
description of a real FE plant."""
from __future__ import annotations

import numpy as np
import pytest

from plant_server.analysis.en50318 import QUANTITIES, check_lines, en50318_check, en50318_ranges
from plant_server.analysis.summary import analyse
from plant_server.analysis.uplift import support_uplift
from plant_server.plants.fe import make_fe_plant

SPAN = 60.0


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.getbasetemp() / "fe_cache"))


# ------------------------------------------------------------------ uplift at the support
def _passage(x):
    """A bump of the wire at the nearest support as the contact point passes it: 40 mm + 5 mm
    per support index, peaking at the support (x = j * SPAN)."""
    j = np.rint(x / SPAN)
    return (0.040 + 0.005 * j) * np.exp(-((x - j * SPAN) / 5.0) ** 2)


def test_uplift_at_the_support_is_the_largest_over_the_window_per_support():
    x = np.linspace(0.0, 600.0, 60001)
    mask = (x >= 240.0) & (x <= 360.0)
    out = support_uplift(x, _passage(x), mask, SPAN)
    assert out["uplift_at_support_mm"] == pytest.approx(70.0, rel=1e-12)  # support 6 at x = 360
    assert out["support_x_m"] == 360.0
    assert [p["x_m"] for p in out["per_support"]] == [240.0, 300.0, 360.0]
    assert [p["max_mm"] for p in out["per_support"]] == pytest.approx([60.0, 65.0, 70.0], rel=1e-12)
    assert out["n"] == mask.sum()


def test_uplift_outside_the_window_does_not_count_and_an_empty_window_gives_none():
    x = np.linspace(0.0, 600.0, 60001)
    up = _passage(x)
    up[x > 400.0] = 1.0  # a metre, but outside the window
    assert support_uplift(x, up, (x >= 240.0) & (x <= 360.0), SPAN)["uplift_at_support_mm"] < 71.0
    empty = support_uplift(x, up, np.zeros(x.size, bool), SPAN)
    assert empty["uplift_at_support_mm"] is None and empty["per_support"] == []


def test_analyse_adds_the_catenary_block_only_for_a_trace_with_the_uplift():
    t = np.arange(0.0, 7.3, 1e-3)  # x = 0..606 m: 10 whole spans
    x = 83.0 * t
    trace = {"t": t, "x": x, "contact_force": 120.0 + 0.0 * t}
    meta = {"plant": {"span": SPAN, "speed_kmh": 298.8}}
    assert "catenary" not in analyse(trace, meta, {"skip_spans": 4})
    res = analyse({**trace, "uplift_support": _passage(x)}, meta, {"skip_spans": 4})
    assert res["catenary"]["uplift_at_support_mm"] == pytest.approx(1e3 * _passage(x)[(x >= 240) & (x <= 360)].max())


# ------------------------------------------------------------------ the check against the ranges
@pytest.fixture(scope="module")
def reference_model():
    return make_fe_plant(model="en50318-2mass", catenary="fe:en50318", speed_kmh=300.0,
                         catenary_params={"spans": 10, "element_size": 0.25, "slack_droppers": 1}).describe()


def _result(**values):
    """A summary's analysis block with every quantity at the middle of its 300 km/h range."""
    r = en50318_ranges()["300"]
    mid = {k: 0.5 * (lo + hi) for k, (lo, hi) in r.items()}
    mid.update(values)
    cf = {k: mid[k] for k, block, _, _ in QUANTITIES if block == "contact_force"}
    return {"contact_force": cf, "catenary": {"uplift_at_support_mm": mid["uplift_at_support_mm"]},
            "window": {"x_start": 240.0, "x_end": 360.0, "reduced": False}}


def test_the_reference_run_inside_its_ranges(reference_model):
    check = en50318_check(_result(), reference_model, 20.0, controlled=False)
    assert check["reference_case"] and check["differs"] == [] and check["speed_kmh"] == 300.0
    assert check["inside"] == check["of"] == 8
    lo, hi = check["quantities"]["std"]["range"]
    assert (lo, hi) == (32, 40)


def test_a_value_just_outside_its_range_is_out_and_the_edges_are_in(reference_model):
    check = en50318_check(_result(std=40.0, uplift_at_support_mm=54.9), reference_model, 20.0, controlled=False)
    assert check["quantities"]["std"]["inside"] and not check["quantities"]["uplift_at_support_mm"]["inside"]
    assert check["inside"] == 7
    lines = check_lines(check)
    assert "7 of 8 inside" in lines[0]
    assert [line for line in lines if line.rstrip().endswith("OUT")] == \
        [line for line in lines if "uplift at the support" in line]


@pytest.mark.parametrize("change, words", [
    (dict(catenary_params={"spans": 10, "presag": 0.055}), "catenary presag"),
    (dict(catenary_params={"spans": 10, "slack_droppers": 0}), "catenary slack_droppers"),
    (dict(preload=100.0), "pantograph preload"),
])
def test_what_differs_from_the_reference_case_is_named(change, words):
    kw = dict(model="en50318-2mass", catenary="fe:en50318", speed_kmh=300.0, catenary_params={"spans": 10})
    model = make_fe_plant(**{**kw, **change}).describe()
    check = en50318_check(_result(), model, 20.0, controlled=False)
    assert not check["reference_case"] and any(words in d for d in check["differs"])
    assert "NOT the reference case" in check_lines(check)[0]


def test_control_another_window_or_filter_are_not_the_reference_case(reference_model):
    moved = _result()
    moved["window"] = {"x_start": 180.0, "x_end": 420.0, "reduced": False}
    for args, words in (((_result(), reference_model, 20.0, True), "control force"),
                        ((moved, reference_model, 20.0, False), "evaluation window"),
                        ((_result(), reference_model, 30.0, False), "filter")):
        check = en50318_check(*args[:3], controlled=args[3])
        assert not check["reference_case"] and any(words in d for d in check["differs"])


def test_no_check_without_ranges_for_the_run(reference_model):
    assert en50318_check(_result(), {**reference_model, "model": "thesis-2mass"}, 20.0, False) is None
    slow = {**reference_model, "speed": {"kind": "constant", "v_kmh": 200.0}}
    assert en50318_check(_result(), slow, 20.0, False) is None
    lumped = {**reference_model, "catenary": {"name": "SYT 15/15"}}
    assert en50318_check(_result(), lumped, 20.0, False) is None
