"""design/effort.py: the predicted control against runs of the plant where the first-order
model is exact (a straight, uniform wire whose only unevenness is its pre-sag; the roll at the
stagger), and the weight / scale choice against the actuator's range."""
import numpy as np
import pytest

from tests.controller_client.ctl_helpers import welcome_for
from controller_client.controllers import make_controller
from controller_client.design.effort import HEADROOM, Predictor, fit_scale, fit_weight, law_closed_loop
from controller_client.design.model import actuator_model, linear_plant
from plant_server.plants.lumped import make_plant

SPANS, SKIP = 10, 2


def control_harmonics(plant, ctl, count: int = 3):
    """(predicted, measured) amplitudes of the control's first harmonics of v / L."""
    w = welcome_for(plant)
    ctl.reset(w)
    d = plant.describe()
    lp = linear_plant(d)
    pred = Predictor(lp, d)
    if getattr(ctl, "na", 0):  # lqr-actuator: its own augmented loop
        A_cl, c_u = ctl.A - ctl.B @ ctl.K, -ctl.K[0]
    else:
        A_cl, c_u = law_closed_loop(lp, actuator_model(d), ctl.K)
    predicted = pred.amplitudes(A_cl, c_u, count)
    span, v = plant.catenary.span, plant.speed.v
    steps = int(round(SPANS * span / v / plant.dt))
    names = [m for m, _ in plant.measurements]
    y, U, X = plant.reset(), [], []
    for k in range(steps):
        u = ctl(k, y)
        U.append(u[0])
        X.append(y[names.index("x")])
        y = plant.step(u)
    U, X = np.array(U), np.array(X)
    keep = (X >= SKIP * span) & (X < (SPANS - SKIP) * span)  # whole spans: the harmonics fall on bins
    u = U[keep] - U[keep].mean()
    F = np.fft.rfft(u) / u.size
    f = np.fft.rfftfreq(u.size, plant.dt)
    measured = [2 * abs(F[np.argmin(abs(f - h * v / span))]) for h in range(1, count + 1)]
    return np.array(predicted), np.array(measured)


def line(**kw) -> dict:
    return {"k0": 2000.0, "alpha": 0.0, "span": 65.0, "damping": 200.0, "zigzag": 0.0, "presag": 0.0, **kw}


@pytest.mark.parametrize("model, actuator, controller", [("thesis-2mass", "frame", "lqr"),
                                                          ("thesis-3mass", "air-spring", "lqr-actuator")])
def test_a_pre_sag_alone_is_predicted_exactly(model, actuator, controller):
    """Uniform stiffness, no stagger: the plant is linear about its operating point and the
    pre-sag w(x) is a pure wire-height input; the prediction is then the plant's own answer
    (what remains: the 1 ms sampling)."""
    p = make_plant(model=model, catenary="analytic", catenary_params=line(presag=0.01), speed_kmh=250.0,
                   actuator=actuator)
    predicted, measured = control_harmonics(p, make_controller(controller))
    assert predicted == pytest.approx(measured, rel=0.02)  # measured: within 1.5 %


def test_the_roll_at_the_stagger_is_carried():
    """A uniform wire without pre-sag: the only unevenness is the contact point's roll at the
    stagger, F y(x)^2 / k_roll (4.9 mm at the supports on the thesis 2-mass model)."""
    p = make_plant(model="thesis-2mass", catenary="analytic", catenary_params=line(zigzag=0.3), speed_kmh=250.0,
                   actuator="frame")
    predicted, measured = control_harmonics(p, make_controller("lqr"), count=2)
    assert predicted == pytest.approx(measured, rel=0.03)  # measured: within 1.7 %


def test_an_ideal_actuator_keeps_the_floor_and_the_air_spring_raises_the_weight():
    two = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="frame")
    c = make_controller("lqr")
    c.reset(welcome_for(two))
    assert c.r == 0.1  # R_FLOOR (chosen on the trade-off front)
    three = make_plant(model="thesis-3mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="air-spring")
    d = three.describe()
    lp, act = linear_plant(d), actuator_model(d)
    c.reset(welcome_for(three))
    assert c.r > 0.3
    pred = Predictor(lp, d)
    lo, hi = pred.extremes(*law_closed_loop(lp, act, c.K))
    assert lo == pytest.approx(HEADROOM * act.lo, rel=1e-3) and hi < HEADROOM * act.hi  # -10 N binds
    assert make_controller("lqr", {"r": 0.05}).r == 0.05  # given: used as given


def test_weight_and_scale_searches():
    extremes = lambda r: (-20.0 / r, 20.0 / r)  # a control shrinking as 1/r
    assert fit_weight(extremes, 1.0, -100.0, 100.0) == 1.0  # fits at the floor
    assert fit_weight(extremes, 1.0, -10.0, 100.0) == pytest.approx(20.0 / (HEADROOM * 10.0), rel=1e-6)
    assert fit_scale(lambda s: (-30.0 * s, 5.0 * s), -10.0, 100.0) == pytest.approx(HEADROOM * 10.0 / 30.0, rel=1e-6)
    unstable = lambda s: (-np.inf, np.inf) if s > 0.5 else (-s, s)
    assert fit_scale(unstable, -10.0, 10.0) == pytest.approx(0.5, abs=1e-6)
