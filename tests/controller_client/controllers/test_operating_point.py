"""The full-state laws leave the mean contact force where the passive pantograph has it: they
read their states about the plant's operating point (linear_model.operating_point.state) and the
positions' running mean (design/mean_tracker.py). Before, they fed the measured positions back
as deviations from the linear model's origin and moved the mean force: lqr on the FE plant
-30 %, on the lumped 2-mass model +8 % (docs/control-study.md, What every row reports)."""
import math

import numpy as np
import pytest

from controller_client.controllers import make_controller
from controller_client.design.mean_tracker import MeanTracker
from controller_client.design.model import DesignError, StateReader, linear_plant
from plant_server.analysis.contact import contact_statistics
from plant_server.plants.fe import make_fe_plant
from plant_server.plants.lumped import make_plant
from tests.controller_client.ctl_helpers import welcome_for

TOLERANCE = 0.03  # of passive's mean contact force (the study's MEAN flag)


def mean_force(p, ctl: str, spans: float, skip: int) -> float:
    c = make_controller(ctl, {})
    c.reset(welcome_for(p))
    names = [n for n, _ in p.measurements]
    span = p.describe()["catenary"]["span"]
    n = int(round(spans * span / (p.describe()["speed"]["v_kmh"] / 3.6) / p.dt))
    y = p.reset()
    ys = [y]
    for k in range(n):
        y = p.step(c(k, y))
        ys.append(y)
    Y = np.array(ys)
    t = p.t0 + np.arange(len(Y)) * p.dt
    return contact_statistics(t, Y[:, names.index("x")], Y[:, names.index("contact_force")], span=span,
                              skip_spans=skip)["mean"]


@pytest.mark.parametrize("model, controller", [("thesis-2mass", "lqr"), ("thesis-3mass", "lqr"),
                                               ("thesis-2mass", "lqr-actuator")])
def test_lumped_lq_laws_keep_passives_mean_force(model, controller):
    p = make_plant(model=model, catenary="SYT 15/15", speed_kmh=200.0, actuator="frame",
                   actuator_params={"bandwidth_hz": math.inf})
    ref = mean_force(p, "passive", 4, 1)
    assert mean_force(p, controller, 4, 1) == pytest.approx(ref, rel=TOLERANCE)


def test_fe_lqr_keeps_passives_mean_force():
    v, spans = 250.0, 3.0
    p = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 15/15", speed_kmh=v, actuator="frame",
                      duration=spans * 65.0 / (v / 3.6))
    ref = mean_force(p, "passive", spans, 1)
    assert mean_force(p, "lqr", spans, 1) == pytest.approx(ref, rel=TOLERANCE)


def test_state_reader_subtracts_the_operating_point_and_an_older_plant_means_zeros():
    p = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=200.0)
    model = p.describe()
    w = welcome_for(p)
    names = [n for n, _ in p.measurements]
    y = np.random.default_rng(1).normal(size=len(names)) * 1e-2
    lp = linear_plant(model)
    raw = np.array([y[names.index(s)] for s in lp.states])
    op = model["linear_model"]["operating_point"]["state"]
    origin = np.array([op.get(s, 0.0) for s in lp.states])
    assert abs(origin[lp.si("z_head")]) > 5e-3  # the pre-sag: the origin is not where the head runs
    assert np.allclose(StateReader(lp, w, mean_window=0)(list(y)), raw - origin, rtol=0, atol=1e-15)
    old = {**model, "linear_model": {**model["linear_model"], "operating_point": {
        k: v for k, v in model["linear_model"]["operating_point"].items() if k != "state"}}}
    assert np.array_equal(StateReader(linear_plant(old), w, mean_window=0)(list(y)), raw)
    for bad in ({"z_nothing": 0.0}, {"z_head": float("nan")}, [0.0]):
        broken = {**model, "linear_model": {**model["linear_model"], "operating_point": {
            **model["linear_model"]["operating_point"], "state": bad}}}
        with pytest.raises(DesignError, match="operating_point.state|operating_point'\\]\\['state"):
            linear_plant(broken)


def test_the_tracker_is_the_mean_of_the_passive_positions_over_its_window():
    A = np.array([[0.0, 1.0], [-4.0, -0.5]])  # one mass: k/m = 4, so G0 = 1/4 per unit force over m
    B = np.array([[0.0], [1.0]])
    tr = MeanTracker(A, B, np.array([0.3]), n=4)
    assert tr.g0 == pytest.approx([0.25])
    means = [tr.push(np.array([1.0]), 2.0)[0] for _ in range(4)]  # q - G0 f = 0.5, from 0.3 in the window
    assert means == pytest.approx([0.35, 0.4, 0.45, 0.5])
    assert tr.push(np.array([1.0]), 2.0)[0] == pytest.approx(0.5)
