"""Modal analysis of the FE catenary (models/fe/modes.py) against taut strings, the cache,
and the 3-mass model's target taken from it (models/pantograph/modal.modal_target)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant_server.models.fe import modes, static_cache
from plant_server.models.fe.params import fe_catenary_params
from plant_server.models.pantograph.modal import THESIS_MODE_HZ, lowest_mode
from plant_server.plants.lumped import make_plant


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.getbasetemp() / "fe_cache"))


def strings(element_size: float = 0.25) -> dict:
    """EN 50318's wires over 3 spans as bare strings: no bending, droppers of 1e-6 N/m, no
    steady arms, the messenger pinned at every support, the contact wire at the two ends."""
    return fe_catenary_params("en50318", {"spans": 3, "contact_EI": 0.0, "messenger_EI": 0.0,
                                          "dropper_stiffness": 1e-6, "steady_arm_stiffness": 0.0,
                                          "messenger_support_stiffness": math.inf, "element_size": element_size})


def test_bare_wires_have_the_modes_of_taut_strings():
    """Contact wire: one string of 3 L pinned at its ends, f_n = n c / (6 L). Messenger: three
    strings of L, f = c / (2 L) three times. The messenger mode whose spans alternate has a
    slope continuous at the supports and is exact; the other two have a kink there, which the
    cubic (C1) elements round off: an O(h) error, halving with the element."""
    p = strings()
    L = p["span"]
    c_cw = math.sqrt(p["contact_tension"] / p["contact_mass"])
    c_mw = math.sqrt(p["messenger_tension"] / p["messenger_mass"])
    f = modes.eigenfrequencies(p, 8)
    cw = np.array([f[0], f[1], f[2], f[6], f[7]])
    assert cw == pytest.approx(np.array([1, 2, 3, 4, 5]) * c_cw / (6 * L), rel=1e-6)
    assert f[3] == pytest.approx(c_mw / (2 * L), rel=1e-6)
    err = f[4:6] / (c_mw / (2 * L)) - 1.0
    assert np.all(err > 0) and np.all(err < 1.5e-3)
    coarse = modes.eigenfrequencies(strings(0.5), 8)[4:6] / (c_mw / (2 * L)) - 1.0
    assert coarse == pytest.approx(2 * err, rel=0.05)


def test_the_catenary_band_ends_at_the_string_rule_and_starts_lower():
    """EN 50318 (no stitch wire): the top of the first band (neighbouring spans in opposition,
    the supports nodes) is the span string of both wires, sqrt((T_c + T_m)/(rho_c + rho_m))/2L,
    within 0.5 % (the droppers tie the wires at 9 points, not everywhere); the lowest mode
    (all spans together, the contact wire moving at the soft steady arms) lies below it."""
    p = fe_catenary_params("en50318")
    f = modes.band("en50318")
    assert f.size == p["spans"] and np.all(np.diff(f) > 0)
    assert f[-1] == pytest.approx(modes.string_rule_hz(p), rel=5e-3)
    assert 0.75 * f[-1] < f[0] < 0.9 * f[-1]
    assert modes.lowest_mode_hz("fe:en50318") == f[0]


def test_the_band_is_cached_on_disk(monkeypatch):
    first = modes.band("en50318", {"spans": 4})
    key = modes.band_key(fe_catenary_params("en50318", {"spans": 4}))
    assert static_cache.cache_path(key, modes.CACHE_KIND).exists()
    modes.clear_memory_cache()

    def no_solve(*a, **k):
        raise AssertionError("solved again despite the cache")

    monkeypatch.setattr(modes, "eigenfrequencies", no_solve)
    assert np.array_equal(modes.band("en50318", {"spans": 4}), first)


def test_lumped_only_keys_are_ignored_and_others_the_fe_model_refuses_are_named():
    assert modes.band("SYT 15/15", {"damping": 10.0, "presag": 0.02}) is modes.band("SYT 15/15")
    with pytest.raises(ValueError, match="catenary_mode_hz"):
        modes.band("SYT 15/15", {"dropper_spacing": [9.0]})


@pytest.mark.parametrize("catenary", ["SYT 7.0/9.8", "SYT 15/15"])
def test_three_mass_model_targets_the_catenarys_lowest_mode(catenary):
    plant = make_plant(model="thesis-3mass", catenary=catenary, speed_kmh=250.0)
    target = modes.lowest_mode_hz(catenary)
    f, _ = lowest_mode(np.array(plant.describe()["linear_model"]["A"]))
    assert f == pytest.approx(target, rel=1e-9)
    d = plant.describe()["modal_catenary"]
    assert d["target_hz"] == target and "FE catenary" in d["target_source"]
    given = make_plant(model="thesis-3mass", catenary=catenary, speed_kmh=250.0,
                       overrides={"catenary_mode_hz": 0.75})
    assert lowest_mode(np.array(given.describe()["linear_model"]["A"]))[0] == pytest.approx(0.75, rel=1e-9)
    assert given.describe()["modal_catenary"]["target_source"].startswith("given")


def test_the_analytic_catenary_keeps_the_thesis_value():
    plant = make_plant(model="thesis-3mass", catenary="analytic", speed_kmh=250.0)
    assert plant.describe()["modal_catenary"]["target_hz"] == THESIS_MODE_HZ
    assert lowest_mode(np.array(plant.describe()["linear_model"]["A"]))[0] == pytest.approx(THESIS_MODE_HZ, rel=1e-9)
