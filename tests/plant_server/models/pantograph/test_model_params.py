"""Parameter sets: the numbers come from the data file, overrides and errors are explicit."""

import dataclasses
import tomllib
from pathlib import Path

import pytest

from plant_server.models.pantograph.params import known_sets, load_params, parse_polynomial

DATA = Path(__file__).resolve().parents[4] / "plant_server" / "data" / "pantographs.toml"
RAW = tomllib.loads(DATA.read_text())


def test_known_sets():
    assert set(known_sets()) == {"en50318-2mass", "thesis-2mass", "thesis-3mass", "dsa380-3mass"}


@pytest.mark.parametrize("name", ["en50318-2mass", "thesis-2mass"])
def test_two_mass_values_match_the_data_file(name):
    raw, p = RAW[name], load_params(name)
    assert p.body_names == ("frame", "head")
    assert p.masses == (raw["m2"], raw["m1"])  # roof -> head
    assert p.stiffness == (raw["k2"], raw["k1"])
    assert p.damping == (raw["c2"], raw["c1"])
    assert p.head_roll == ("j1" in raw)


def test_thesis_roll_stop_and_preload_choices():
    raw, p = RAW["thesis-2mass"], load_params("thesis-2mass")
    assert (p.j1, p.b, p.l, p.ks, p.ds) == (raw["j1"], raw["b"], raw["l"], raw["ks"], raw["ds"])
    assert p.preload is None and p.preload_choices == (50.0, 60.0)
    assert p.aero_kind == "thesis-table" and p.aero_body == "head"


def test_dsa380_chain_order_and_aero_formula():
    raw, p = RAW["dsa380-3mass"], load_params("dsa380-3mass")
    assert p.body_names == ("lower", "upper", "head")
    assert p.masses == tuple(reversed(raw["m"]))
    assert p.stiffness == tuple(reversed(raw["k"]))  # lower-roof, upper-lower, head-upper
    assert p.preload == raw["static_uplift"] == 70.0
    assert p.aero_kind == "polynomial" and p.aero_body == "upper"
    assert p.aero_coeffs == (-0.2, 0.0017, 0.00095)
    assert p.ks == 0.0  # no stop in this set


def test_en50318_has_no_aero_and_no_stop():
    p = load_params("en50318-2mass")
    assert p.aero_kind == "none" and p.ks == 0.0 and p.preload == 120.0
    assert p.contact_stiffness == 50000.0


def test_thesis_3mass_is_thesis_2mass_plus_modal_mass():
    two, three = load_params("thesis-2mass"), load_params("thesis-3mass")
    assert three.modal and not two.modal
    assert (three.masses, three.stiffness, three.damping, three.j1) == (two.masses, two.stiffness, two.damping, two.j1)
    # the target is the catenary's lowest mode unless given (tests/plant_server/models/fe/test_fe_modes.py)
    assert three.catenary_mode_hz is None and three.m_c is None
    assert load_params("thesis-3mass", {"m_c": 40.0}).m_c == 40.0
    assert load_params("thesis-3mass", {"catenary_mode_hz": 0.8}).catenary_mode_hz == 0.8


def test_overrides_apply_by_thesis_numbering():
    p = load_params("dsa380-3mass", {"m1": 8.0, "k3": 1.0, "c2": 5.0, "static_uplift": 80.0})
    assert p.masses == (5.8, 6.0, 8.0)  # m1 = head
    assert p.stiffness[0] == 1.0  # k3 = lower-roof
    assert p.damping[1] == 5.0
    assert p.preload == 80.0
    assert dict(p.values)["m1"] == 8.0


def test_unknown_override_names_the_key_and_the_allowed_ones():
    with pytest.raises(ValueError) as err:
        load_params("thesis-2mass", {"k9": 1.0})
    msg = str(err.value)
    assert "'k9'" in msg and "thesis-2mass" in msg
    for allowed in ("k1", "c2", "j1", "ks", "ds", "preload"):
        assert allowed in msg


@pytest.mark.parametrize("bad", [{"m1": -1.0}, {"k1": -5.0}, {"m2": float("nan")}, {"k1": "stiff"}])
def test_bad_override_values(bad):
    with pytest.raises(ValueError):
        load_params("en50318-2mass", bad)


def test_frozen():
    p = load_params("en50318-2mass")
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.ks = 1.0


def test_unknown_name_lists_the_sets():
    with pytest.raises(ValueError, match="en50318-2mass"):
        load_params("no-such-pantograph")


def test_load_from_a_toml_path(tmp_path):
    single = tmp_path / "mine.toml"
    single.write_text('description = "mine"\nm1 = 8.0\nk1 = 5000.0\nc1 = 5.0\nm2 = 12.0\nk2 = 40.0\nc2 = 60.0\n'
                      'static_uplift = 90.0\n')
    p = load_params(single)
    assert p.masses == (12.0, 8.0) and p.preload == 90.0 and p.name == "mine"
    many = tmp_path / "many.toml"
    many.write_text("[a]\nm = [7.0, 6.0, 5.0]\nk = [1.0, 2.0, 3.0]\nc = [0.0, 0.0, 1.0]\nstatic_uplift = 70.0\n"
                    "[b]\nm1 = 1.0\nk1 = 1.0\nc1 = 1.0\nm2 = 1.0\nk2 = 1.0\nc2 = 1.0\nstatic_uplift = 1.0\n")
    with pytest.raises(ValueError, match="#NAME"):
        load_params(many)
    assert load_params(f"{many}#a").masses == (5.0, 6.0, 7.0)
    with pytest.raises(ValueError, match="not found"):
        load_params(tmp_path / "absent.toml")


def test_parse_polynomial():
    assert parse_polynomial("0.00095*v^2 + 0.0017*v - 0.2") == (-0.2, 0.0017, 0.00095)
    assert parse_polynomial("3 - v") == (3.0, -1.0)
    assert parse_polynomial("2e-3*v^3") == (0.0, 0.0, 0.0, 2e-3)
    with pytest.raises(ValueError):
        parse_polynomial("__import__('os')")
