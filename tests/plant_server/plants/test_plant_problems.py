"""plant_problems (plants/base.py): what a run checks of any plant before it touches its results
folder, every problem at once; a user's plant that fails the check, or fails later before step 0,
leaves the folder's previous run as it was. The bad plants are files of their own, as a user's."""
from __future__ import annotations

import importlib.util

import pytest

from controller_client.inline import InlineController
from mass_spring import MassSpring, PDController
from plant_server.api import serve_plant
from plant_server.plants.base import PlantProblems, plant_problems
from plant_server.plants.lumped import make_plant

BAD = '''
import numpy as np

class Bad:
    dt = float("nan")
    measurements = (("y", "m", "extra"), ("v", 3), ("k", "1"), ("x,y", "m"))
    controls = (("force", "N", 50.0, -50.0), ("force", "N", -1.0, 1.0))

    def reset(self):
        return [0.0, 0.0, 0.0]

    def step(self, u):
        return [0.0, 0.0, 0.0]

    def describe(self):
        return {"A": np.eye(2)}
'''

HUGE = '''
class Huge:
    dt = 0.001
    measurements = (("x", "m"),)
    controls = (("force", "N", -1.0, 1.0),)

    def reset(self):
        return [float("inf")]

    def step(self, u):
        return [0.0]

    def describe(self):
        return {"table": "x" * 2_000_000}
'''

ONCE = '''
class Once:
    """describe() works once, then fails: a plant the check cannot see through."""
    dt = 0.001
    measurements = (("x", "m"), ("v", "m/s"))
    controls = (("force", "N", -50.0, 50.0),)
    calls = 0

    def reset(self):
        return [0.0, 0.0]

    def step(self, u):
        return [0.0, 0.0]

    def describe(self):
        self.calls += 1
        if self.calls > 1:
            raise RuntimeError("the model file went away")
        return {}
'''


def user_plant(tmp_path, source: str, name: str):
    path = tmp_path / f"{name.lower()}_plant.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, name)()


def previous_run(tmp_path):
    """A results folder holding a good run, and what is in it (every file and its bytes)."""
    out = tmp_path / "results"
    serve_plant(MassSpring(), n_steps=50, endpoint=f"inline://prev-{tmp_path.name}", out_dir=out,
                on_listening=lambda a: InlineController(PDController(), a, name="pd"))
    return out, snapshot(out)


def snapshot(d):
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_the_shipped_plant_and_the_example_have_no_problem():
    assert plant_problems(make_plant(model="en50318-2mass", speed_kmh=250.0)) == []
    assert plant_problems(MassSpring()) == []


def test_every_problem_is_listed_at_once(tmp_path):
    problems = plant_problems(user_plant(tmp_path, BAD, "Bad"))
    text = "\n".join(problems)
    assert "dt must be a positive finite number of seconds, got nan" in text
    assert "measurements[0] must be (name, unit), got ('y', 'm', 'extra')" in text
    assert "measurements[1]: the unit must be text, got 3" in text
    assert "measurements[3]: the name 'x,y' has ','" in text
    assert "controls[0]: lo 50.0 is above hi -50.0" in text
    assert "controls[1]: the name 'force' is given twice" in text
    assert "measurements[2]: 'k' names a trace column of its own (k, t, controller); rename it" in text
    assert "describe() must return plain data that JSON encodes" in text and "ndarray" in text
    assert len(problems) == 8, problems  # reset is not judged against measurements that are not all right


def test_a_description_over_the_frame_limit_and_a_non_finite_y0(tmp_path):
    plant = user_plant(tmp_path, HUGE, "Huge")
    problems = plant_problems(plant)
    assert len(problems) == 2, problems
    assert "over the frame limit of 1048576 bytes (transport.max_frame)" in problems[0]
    assert problems[1] == "reset() returned non-finite values: x=inf"
    assert len(plant_problems(plant, max_frame=4 << 20)) == 1


def test_wrong_length_of_reset_and_a_missing_method(tmp_path):
    class Short(MassSpring):
        def reset(self):
            return [0.0]

    class Blind(MassSpring):
        describe = None

    assert plant_problems(Short()) == ["reset() returned 1 value, but measurements names 2"]
    assert plant_problems(Blind()) == ["describe() is missing: give a method returning a dict (it may be empty)"]


@pytest.mark.processes  # the results folder's writer is a process of its own
@pytest.mark.parametrize("source, name, words", [
    (BAD, "Bad", "measurements[0] must be (name, unit)"),
    (HUGE, "Huge", "over the frame limit"),
])
def test_serve_plant_refuses_before_the_results_folder_is_touched(tmp_path, source, name, words):
    out, before = previous_run(tmp_path)
    listening = []
    with pytest.raises(PlantProblems) as err:
        serve_plant(user_plant(tmp_path, source, name), n_steps=50, endpoint="tcp://127.0.0.1:0", out_dir=out,
                    on_listening=listening.append)
    assert words in str(err.value) and f"plant {name} cannot be served" in str(err.value)
    assert str(err.value).count("\n  - ") == len(err.value.problems) >= 2
    assert listening == [] and snapshot(out) == before  # no .previous-run/, no new run.json

    fresh = tmp_path / "never"
    with pytest.raises(PlantProblems):
        serve_plant(user_plant(tmp_path, source, name), n_steps=50, endpoint="inline://x", out_dir=fresh)
    assert not fresh.exists()


@pytest.mark.processes
def test_a_failure_after_the_check_and_before_step_0_restores_the_previous_run(tmp_path):
    out, before = previous_run(tmp_path)
    with pytest.raises(RuntimeError, match="the model file went away"):
        serve_plant(user_plant(tmp_path, ONCE, "Once"), n_steps=50, endpoint=f"inline://once-{tmp_path.name}",
                    out_dir=out)
    assert snapshot(out) == before
