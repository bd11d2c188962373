"""Every registered controller through make_controller, and a user's own from a file."""
from pathlib import Path

import numpy as np
import pytest

from tests.controller_client.ctl_helpers import plant, run, stats, welcome_for
from controller_client.controllers import REGISTRY, ControllerLoadError, make_controller

ROOT = Path(__file__).resolve().parents[3]
THESIS = ["pid-ideal", "inertia", "lqr", "lqr-tv", "lqr-actuator"]
ACTUATOR = {"pid-ideal": "head", "lqr-actuator": "air-spring"}  # the others: an ideal force at the frame


# pid-ideal refuses the 3-mass model at the head (no stable default loop: test_pid.py)
@pytest.mark.parametrize("name, model", [(n, m) for n in THESIS for m in ("thesis-2mass", "thesis-3mass")
                                         if (n, m) != ("pid-ideal", "thesis-3mass")])
def test_registered_and_runs_a_span(name, model):
    assert name in REGISTRY
    p = plant(ACTUATOR.get(name, "frame"), model=model)
    c = make_controller(name)
    Y, U = run(p, c, spans=1)
    lo, hi = p.controls[0][2:]
    assert U.shape == (len(Y) - 1, 1) and np.all(np.isfinite(U)) and U.min() >= lo and U.max() <= hi
    assert Y[:, [n for n, _ in p.measurements].index("in_contact")].min() == 1.0  # never lost contact


@pytest.mark.parametrize("name", THESIS)
def test_every_stateful_controller_can_warm_start(name):
    c = make_controller(name)
    p = plant(ACTUATOR.get(name, "frame"))
    c.reset(welcome_for(p))
    y = p.reset()
    c.warm_start(5, [[j, *y] for j in range(5)])
    assert np.all(np.isfinite(c(5, y)))


def test_params_pass_through_and_bad_ones_are_refused():
    c = make_controller("lqr", {"q_force": 2.0, "r": 0.1})
    assert (c.q_force, c.r) == (2.0, 0.1)
    assert make_controller("inertia", {"gains": "top"}).g_frame == 0.99
    with pytest.raises(ControllerLoadError, match="unknown parameter 'q_forse' .did you mean 'q_force'"):
        make_controller("lqr", {"q_forse": 1.0})


def test_the_readme_example_controller_runs():
    spec = f"{ROOT / 'examples' / 'my_controller.py'}:Skyhook"
    p = plant("frame")
    s0 = stats(p, run(p, make_controller("passive"))[0])
    c = make_controller(spec, {"c": 300.0})
    assert type(c).__name__ == "Skyhook" and c.c == 300.0
    Y, U = run(p, c)
    assert stats(p, Y)["std"] < s0["std"]  # sky-hook damping of the frame helps
    assert np.all(np.abs(U) <= 2000.0)
