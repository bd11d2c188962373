"""`[[plant.pantographs]]` (plant_server/config/pantographs.py): checked like every key, each
problem with its key path; built into a grouped FE plant; refused on a lumped catenary."""
from __future__ import annotations

import pytest

from plant_server.config.errors import ScenarioError
from plant_server.config.scenario import load_scenario, scenario_from_dict
from plant_server.launch import build_plant
from tests.kit import ROOT

DOUBLE = ROOT / "scenarios" / "double"


def raw(*pantographs, **plant) -> dict:
    return {"run": {"duration": 0.5, "x0": 200.0},
            "plant": {"model": "thesis-2mass", "catenary": "fe:SYT 15/15", "speed": 250.0, "preload": 60.0,
                      "pantographs": list(pantographs), **plant}}


def problems_of(r: dict) -> list[str]:
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(r)
    return e.value.problems


def test_without_the_array_the_plant_has_one_pantograph():
    sc = scenario_from_dict({"run": {"duration": 0.5}, "plant": {"speed": 250.0}})
    assert sc.plant.pantographs == ()


def test_each_pantograph_takes_plants_keys_unless_it_gives_its_own():
    sc = scenario_from_dict(raw({"name": "lead"}, {"name": "trail", "position": 200.0, "preload": 90.0,
                                                    "actuator": "none", "overrides": {"m1": 8.0}}))
    lead, trail = sc.plant.pantographs
    assert (lead.name, lead.position, lead.preload, lead.actuator, lead.overrides) == ("lead", 0.0, 60.0, "frame", {})
    assert (trail.position, trail.preload, trail.actuator, trail.overrides) == (200.0, 90.0, "none", {"m1": 8.0})
    assert trail.model == "thesis-2mass" and trail.direction == "closed"


@pytest.mark.parametrize("pantographs, expected", [
    (({"name": "lead", "mass": 3},), "plant.pantographs[0].mass: unknown key"),
    (({"name": "lead"}, {"name": "lead", "position": 10.0}), "plant.pantographs[1].name: 'lead' is already"),
    (({"name": "lead.1"},), "plant.pantographs[0].name: a group (pantograph) name must be"),
    (({"position": 0.0},), "plant.pantographs[0].name: missing"),
    (({"name": "lead", "position": 5.0},), "plant.pantographs[0].position: the first (leading) pantograph is at 0"),
    (({"name": "lead"}, {"name": "trail", "position": -3.0}), "plant.pantographs[1].position: -3 m is out of range"),
    (({"name": "lead"}, {"name": "b", "position": 50.0}, {"name": "c", "position": 20.0}),
     "plant.pantographs[2].position: 20 m must be more than plant.pantographs[1]'s 50 m"),
    (({"name": "lead"}, {"name": "trail", "position": "far"}), "plant.pantographs[1].position: expected a number"),
    (({"name": "lead", "actuator": "jet"},), "plant.pantographs[0].actuator: 'jet' is not one of"),
    (({"name": "lead", "preload": True},), "plant.pantographs[0].preload: expected a number"),
])
def test_bad_entries_are_problems_naming_the_key(pantographs, expected):
    found = problems_of(raw(*pantographs))
    assert any(p.startswith(expected) for p in found), found


def test_not_an_array_of_tables_is_a_problem():
    assert problems_of(raw() | {"plant": {**raw()["plant"], "pantographs": 3}}) == [
        "plant.pantographs: expected [[plant.pantographs]] tables (name, position, ...), at least one"]


def test_a_lumped_catenary_refuses_more_than_one_pantograph():
    r = raw({"name": "lead"}, {"name": "trail", "position": 200.0}, catenary="SYT 15/15")
    with pytest.raises(ScenarioError) as e:
        build_plant(scenario_from_dict(r))
    assert "plant.pantographs: 2 pantographs on catenary 'SYT 15/15'" in str(e.value)
    assert "use an fe: catenary" in str(e.value)


def test_a_pantographs_unused_parameter_is_named_by_its_path():
    r = raw({"name": "lead"}, {"name": "trail", "position": 200.0, "overrides": {"mass_head": 8.0}})
    with pytest.raises(ScenarioError) as e:
        build_plant(scenario_from_dict(r))
    assert "plant.pantographs[1].overrides.mass_head: not a parameter of pantograph 'thesis-2mass'" in str(e.value)


def test_a_trailing_pantograph_before_the_catenary_start_says_what_to_give():
    r = raw({"name": "lead"}, {"name": "trail", "position": 200.0})
    r["run"]["x0"] = 50.0
    with pytest.raises(ScenarioError) as e:
        build_plant(scenario_from_dict(r))
    assert "give x0 (run.x0) >= 200 m" in str(e.value)


@pytest.mark.parametrize("name", ["syt15-300-200m.toml", "en50318-300-240m.toml"])
def test_the_shipped_double_scenarios_build_a_grouped_plant(name):
    sc = load_scenario(DOUBLE / name)
    plant = build_plant(sc)
    assert [g.name for g in plant.groups] == ["lead", "trail"]
    assert [c[0] for c in plant.controls] == ["lead.force", "trail.force"]
    y = plant.reset()
    x_lead, x_trail = (y[g.measurements[0]] for g in plant.groups)
    assert x_lead - x_trail == sc.plant.pantographs[1].position > 0.0
    assert plant.speed.position(sc.run.t0 + sc.n_steps * sc.run.dt) <= plant.model.length  # sized to the lead


def test_a_pantograph_with_another_actuator_does_not_take_plants_actuator_params():
    sc = scenario_from_dict(raw({"name": "lead"}, {"name": "trail", "position": 200.0, "actuator": "none"},
                                actuator_params={"bandwidth_hz": 5.0}))
    lead, trail = sc.plant.pantographs
    assert lead.actuator_params == {"bandwidth_hz": 5.0} and trail.actuator_params == {}


def test_one_pantograph_on_a_lumped_catenary_is_the_single_plant_with_its_keys():
    r = raw({"name": "lead", "preload": 90.0, "actuator": "none"}, catenary="SYT 15/15")
    plant = build_plant(scenario_from_dict(r))
    assert plant.describe()["preload"] == 90.0 and plant.controls[0][2:] == (0.0, 0.0)
    assert [m[0] for m in plant.measurements][:3] == ["x", "v", "contact_force"]  # one group: names unprefixed
