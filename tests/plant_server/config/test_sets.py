"""One dotted set (plant_server/config/sets.py) for --set, a study's `set` tables and
pantocosim.run(set=...): text is read as a TOML value, a Python value is applied as given."""
from __future__ import annotations

import json

import pytest

import pantocosim
from plant_server.config.errors import ScenarioError
from plant_server.config.scenario import scenario_from_dict
from plant_server.config.sets import apply_sets, set_dotted
from tests.kit import ROOT

PD = ROOT / "scenarios" / "pd.toml"
ODD = {"nothing": None, "lines": "a\nb", "table": {"a b": 1, "c": [1, None]}, "quoted": 'say "hi" \\ ok'}


def test_python_values_are_applied_as_given():
    raw = {"plant": {"speed": 250.0}}
    keys, problems = apply_sets(raw, {f"controller.params.{k}": v for k, v in ODD.items()}
                                | {"controller.params.with space": 2, "plant.speed": 300})
    assert problems == [] and raw["controller"]["params"] == {**ODD, "with space": 2}
    assert raw["plant"]["speed"] == 300 and "plant.speed" in keys


def test_command_line_text_is_read_as_a_toml_value_else_a_string():
    raw = {}
    _, problems = apply_sets(raw, ["a.n=300", "a.f=2.5", "a.s=\"x y\"", "a.plain=SYT 7.0/9.8", "a.t={ k = 1 }",
                                   "a.l=[1, 2]", "a.b=true", "nokey", "=3"])
    assert raw["a"] == {"n": 300, "f": 2.5, "s": "x y", "plain": "SYT 7.0/9.8", "t": {"k": 1}, "l": [1, 2], "b": True}
    assert problems == ["--set 'nokey': expected KEY=VALUE, e.g. --set plant.speed=300",
                        "--set '=3': expected KEY=VALUE, e.g. --set plant.speed=300"]


def test_a_path_through_a_value_is_a_problem_naming_where():
    raw = {"plant": {"speed": 250.0}}
    assert set_dotted(raw, "plant.speed.max", 1) == "plant.speed.max: plant.speed is not a table"
    assert raw == {"plant": {"speed": 250.0}}
    _, problems = apply_sets(raw, {"plant.speed.max": 1})
    assert problems == ["set plant.speed.max: plant.speed is not a table"]
    with pytest.raises(ScenarioError, match="plant.speed is not a table"):
        scenario_from_dict({"plant": {"speed": 250.0}}, sets=["plant.speed.max=1"])


def test_a_value_set_is_a_copy():
    value = {"a b": [1, 2]}
    raw = {}
    set_dotted(raw, "x.y", value)
    value["a b"].append(3)
    assert raw["x"]["y"] == {"a b": [1, 2]}


def test_a_scenario_takes_a_mapping_of_python_values():
    sc = scenario_from_dict({"run": {"duration": 1.0}, "plant": {"speed": 250.0},
                             "controller": {"name": "pd", "params": {"kp": 1.0}}},
                            sets={f"controller.params.{k}": v for k, v in ODD.items()})
    assert sc.controller.params == {"kp": 1.0, **ODD}


@pytest.mark.processes
def test_pantocosim_run_hands_the_controller_the_values_as_given(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import json\n\nclass Probe:\n    def __init__(self, out, **params):\n"
                     "        with open(out, 'w') as f:\n            json.dump(params, f)\n\n"
                     "    def reset(self, welcome):\n        pass\n\n    def __call__(self, k, y):\n        return [0.0]\n")
    got = tmp_path / "params.json"
    sets = {"run.duration": 0.01, "controller.name": f"{probe}:Probe", "controller.params": {"out": str(got)},
            **{f"controller.params.{k}": v for k, v in ODD.items()}, "controller.params.with space": 1}
    pantocosim.run(PD, set=sets, out=tmp_path / "r")
    assert json.loads(got.read_text()) == {**ODD, "with space": 1}
