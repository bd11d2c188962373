"""A scenario file at the edges of what can be read or served: arrays nested past the TOML reader's
recursion, an output.dir that leaves the working folder, a frame limit no WELCOME fits under.
Each is refused naming the key (exit 2 on the command line), before anything starts."""
import subprocess

import pytest

from tests.kit import ROOT
from tests.plant_server.run_kit import py
from plant_server.plants.base import plant_problems, welcome_size
from plant_server.config.errors import ScenarioError
from plant_server.config.scenario import load_scenario
from plant_server.launch import build_plant
from plant_server.studies.cases import load_study
from protocol.codec import encode

QUICK = ROOT / "scenarios" / "quickstart.toml"


def _nested(depth: int) -> str:
    return "[plant.overrides]\nm1 = " + "[" * depth + "]" * depth + "\n"


@pytest.mark.parametrize("load", [load_scenario, lambda p: load_study([p])], ids=["scenario", "study"])
def test_arrays_nested_past_the_readers_recursion_are_a_scenario_error(tmp_path, load):
    f = tmp_path / "deep.toml"
    f.write_text(_nested(100_000))
    with pytest.raises(ScenarioError, match="nested too deep to read"):
        load(f)


@pytest.mark.processes
def test_on_the_command_line_deep_nesting_exits_2_without_a_traceback(tmp_path):
    f = tmp_path / "deep.toml"
    f.write_text(_nested(100_000))
    r = subprocess.run(py("plant_server", "describe", str(f)), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert f"{f}: 1 problem" in r.stderr and "flatten them" in r.stderr


@pytest.mark.parametrize("folder", ["../escaped/{scenario}", "/tmp/elsewhere", "results/../../x"])
def test_an_output_dir_that_leaves_the_working_folder_is_refused(folder):
    with pytest.raises(ScenarioError) as e:
        load_scenario(QUICK, [f'output.dir="{folder}"'])
    assert f"output.dir: {folder!r} leaves the working folder" in str(e.value) and "--out DIR" in str(e.value)


@pytest.mark.parametrize("folder", ["results/{scenario}", "out", "runs/300/{scenario}"])
def test_an_output_dir_below_the_working_folder_is_taken(folder):
    sc = load_scenario(QUICK, [f'output.dir="{folder}"'])
    assert sc.output.dir == folder


def test_a_frame_limit_under_the_welcome_is_refused_with_the_size_needed():
    sc = load_scenario(QUICK, ["transport.max_frame=1024"])
    plant = build_plant(sc)
    need = welcome_size(plant, sc.controller.params)
    assert need > 1024
    [problem] = [p for p in plant_problems(plant, max_frame=sc.transport.max_frame, params=sc.controller.params)
                 if "transport.max_frame" in p]
    assert f"at least {need}" in problem
    assert not [p for p in plant_problems(plant, max_frame=need, params=sc.controller.params)
                if "transport.max_frame" in p]


def test_the_welcome_size_bounds_the_welcome_a_server_sends():
    """welcome_size takes the longest session id and the largest numbers: never below the real one."""
    from protocol.messages import ControlSignal, Signal, Welcome
    sc = load_scenario(QUICK)
    plant = build_plant(sc)
    real = Welcome(session="0123456789ab", dt=plant.dt, t0=0.0, n_steps=sc.n_steps, scenario_hash=sc.hash,
                   measurements=tuple(Signal(n, u) for n, u in plant.measurements),
                   controls=tuple(ControlSignal(*c) for c in plant.controls), model=plant.describe(),
                   active=True, params=dict(sc.controller.params))
    assert len(encode(real)) <= welcome_size(plant, sc.controller.params) <= len(encode(real)) + 200
