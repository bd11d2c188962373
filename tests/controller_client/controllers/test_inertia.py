"""inertia: the gain sets, the law as implemented, stability with the one-step delay of the
measured accelerations, and what the two sets do in a run."""
import numpy as np
import pytest

from tests.controller_client.ctl_helpers import plant, run, stats, welcome_for
from controller_client.controllers import make_controller
from controller_client.controllers.inertia import GAIN_SETS, Inertia
from controller_client.design.lq import closed_loop_with_delay, zoh


def law(p, **params):
    c = make_controller("inertia", params)
    w = welcome_for(p)
    c.reset(w)
    return c, w


def delayed_and_continuous(c):
    """(spectral radius with the one-step delay, max real part in continuous time without it),
    both on the linear model and ignoring the uncontrolled roll mode."""
    lp = c.lp
    names = list(c.law)
    G = np.array([[c.law[n] for n in names]])
    Cy = np.array([lp.output_row(n)[0] for n in names])
    Dy = np.array([lp.output_row(n)[1] for n in names])
    Ad, Bd = zoh(lp.A, lp.B, 1e-3)
    keep = [i for i, s in enumerate(lp.states) if s not in ("roll", "roll_rate")]
    M = closed_loop_with_delay(Ad, Bd, G, Cy, Dy)
    M = M[np.ix_(keep + [lp.n], keep + [lp.n])]
    # continuous: u = G (Cy x + Dy u)  ->  u = (1 - G Dy)^-1 G Cy x
    Kx = np.linalg.solve(np.eye(1) - G @ Dy, G @ Cy)
    Acl = (lp.A + lp.B @ Kx)[np.ix_(keep, keep)]
    return np.max(np.abs(np.linalg.eigvals(M))), np.max(np.linalg.eigvals(Acl).real)


def test_gain_sets_and_overrides():
    c = Inertia()
    assert (c.g_head, c.g_frame, c.g_vel) == tuple(GAIN_SETS["regular"].values())
    c = Inertia(gains="top", g_vel=10.0)
    assert (c.g_head, c.g_frame, c.g_vel) == (0.5, 0.99, 10.0)
    with pytest.raises(ValueError, match="regular, top"):
        Inertia(gains="max")


def test_law_uses_the_masses_of_the_model():
    c, w = law(plant("frame"))
    assert c.scale == 1.0  # an ideal force at the frame: the set as it is
    assert c.law == pytest.approx({"az_frame": 0.5 * 15.0, "vz_frame": -300.0})  # regular: no head inertia
    assert law(plant("frame"), g_head=0.5)[0].law == pytest.approx(
        {"az_head": 0.5 * 7.2, "az_frame": 0.5 * 15.0, "vz_frame": -300.0})
    y = np.random.default_rng(0).normal(size=len(w.measurements))
    ref = sum(g * y[w.measurement_index(n)] for n, g in c.law.items())
    assert c(0, list(y))[0] == pytest.approx(ref, rel=1e-12)
    y[w.measurement_index("az_frame")] = 1e4
    assert c(0, list(y)) == [2000.0]


def test_regular_is_stable_with_the_one_step_delay():
    rho, re = delayed_and_continuous(law(plant("frame"))[0])
    assert rho < 0.999 and re < 0


def test_top_is_stable_without_the_delay_and_unstable_with_it():
    """Trend 2 of the notes: 99 % frame-inertia compensation needs the acceleration now; with
    the acceleration of the previous step a 13 Hz loop pole leaves the unit circle."""
    rho, re = delayed_and_continuous(law(plant("frame"), gains="top")[0])
    assert re < 0 and rho > 1.002


def test_regular_set_scales_to_the_air_spring():
    """The air spring relieves 10 N: the set is scaled so its predicted request keeps inside."""
    c, _ = law(plant("air-spring", model="thesis-3mass"))
    assert 0.05 < c.scale < 1.0
    assert c.law["vz_frame"] == pytest.approx(-300.0 * c.scale)


def test_regular_beats_passive_and_top_rattles_the_actuator():
    """The frame's force reaches the contact force below the head's mode (4.8 Hz): regular takes
    a fifth off the std of the force low-passed at 4 Hz (measured 24 %) and so beats passive;
    above, the dropper passings (7.5, 15 Hz at 250 km/h) carry most of the std, out of its reach
    (measured 5.5 % on the 20 Hz std)."""
    p = plant("frame")
    Y0 = run(p, make_controller("passive"))[0]
    s0, b0 = stats(p, Y0), stats(p, Y0, filter_hz=4.0)
    Y, U = run(p, make_controller("inertia"))
    s, b = stats(p, Y), stats(p, Y, filter_hz=4.0)
    assert s["std"] < s0["std"] and s["loss_pct"] <= s0["loss_pct"] and np.max(np.abs(U)) < 200
    assert b["std"] <= 0.8 * b0["std"]
    Y, U = run(p, make_controller("inertia", {"gains": "top"}))
    # a 13 Hz oscillation that grows until the actuator limits hold it (against ~11 N rms for regular)
    assert np.max(np.abs(U)) == 2000.0 and np.sqrt(np.mean(U ** 2)) > 500.0
