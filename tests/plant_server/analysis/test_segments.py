"""Per-segment and shadow statistics (analysis/segments.py) on arrays built by hand."""
import numpy as np
import pytest

from plant_server.analysis.segments import SHADOW_NOTE, controller_segments, segment_blocks, shadow_blocks


def test_segments_are_the_runs_of_equal_names():
    assert controller_segments(["a", "a", "b", "b", "b", "a"]) == [("a", 0, 1), ("b", 2, 4), ("a", 5, 5)]
    assert controller_segments([]) == []


def test_segment_statistics_are_those_of_its_part_of_the_window():
    n = 1000
    k = np.arange(n)
    t = k * 0.001
    x = k * 0.1                       # 100 m, span 10 m
    force = 100.0 + np.sin(k / 7.0) * 20.0
    names = np.array(["passive"] * 400 + ["pd"] * 600)
    mask = (x >= 20.0) & (x <= 80.0)
    blocks = segment_blocks(k, t, x, names, force, force, mask, 10.0)
    a, b = blocks
    assert (a["name"], a["from_step"], a["to_step"]) == ("passive", 0, 399)
    assert (b["name"], b["from_step"], b["to_step"]) == ("pd", 400, 999)
    part = force[200:400]
    assert a["window"]["n"] == 200 and a["window"]["from_step"] == 200 and a["window"]["to_step"] == 399
    assert a["window"]["spans"] == pytest.approx(19.9 / 10.0) and a["window"]["share"] == pytest.approx(200 / 601)
    assert a["contact_force"]["mean"] == pytest.approx(part.mean(), rel=1e-14)
    assert a["contact_force"]["std"] == pytest.approx(part.std(), rel=1e-14)
    assert a["contact_force"]["max"] == part.max() and a["notes"] == []
    assert b["window"]["n"] == 401


def test_short_and_outside_segments_say_so():
    k = np.arange(100)
    x = k * 1.0
    names = np.array(["a"] * 10 + ["b"] * 85 + ["c"] * 5)
    mask = (x >= 10) & (x <= 94)
    force = np.ones(100)
    a, b, c = segment_blocks(k, k * 0.01, x, names, force, force, mask, 50.0)
    assert a["window"]["n"] == 0 and "outside the evaluation window" in a["notes"][0]
    assert a["contact_force"]["mean"] is None
    assert b["window"]["spans"] == pytest.approx(84 / 50)  and b["notes"] == []
    names = np.array(["a"] * 50 + ["b"] * 50)
    a, b = segment_blocks(k, k * 0.01, x, names, force, force, mask, 50.0)
    assert "less than one span" in a["notes"][0] and "less than one span" in b["notes"][0]


def test_a_shadow_is_its_requested_control_beside_the_active_one_at_the_same_steps():
    k = np.arange(10)
    active = {"force": np.arange(10, dtype=float)}
    mask = k >= 2
    ks = np.array([1, 2, 3, 5, 8])   # it answered a few steps only; step 1 is outside the window
    u = np.array([[10.0], [1.0], [2.0], [4.0], [9.0]])
    (b,) = shadow_blocks(k, mask, active, {"force": "N"}, {"soft": (ks, u)})
    assert b["name"] == "soft" and b["answered"] == 5 and b["window_steps"] == 4 and b["notes"] == [SHADOW_NOTE]
    r = b["requested_control"]["force"]
    assert r["unit"] == "N"
    assert r["shadow"]["mean"] == pytest.approx(np.mean([1, 2, 4, 9]))
    assert r["active"]["mean"] == pytest.approx(np.mean([2, 3, 5, 8]))
    assert r["difference_rms"] == pytest.approx(1.0)
    assert "not applied" in SHADOW_NOTE
