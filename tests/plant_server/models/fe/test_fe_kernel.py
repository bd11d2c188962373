"""The FE step's compiled kernel (models/fe/_fekernel.c) against its numpy/LAPACK twin
(models/fe/kernel.py) and against a direct solve: the same equations, so the same answers to
rounding, on the EN 50318 catenary at 300 km/h (slack droppers, contact loss), and the common
active set's Schur path against the general small system."""
import math
import os
import shutil

import numpy as np
import pytest

from plant_server.models.fe import kernel
from plant_server.models.fe.step import CoupledStepper
from plant_server.plants.fe import make_fe_plant

NEEDS_BUILD = shutil.which("cc") is not None or shutil.which("gcc") is not None
NEEDS_COMPILED = pytest.mark.skipif(kernel.IMPLEMENTATION != "compiled", reason="plant_server.models.fe._fekernel was not built (no C compiler)")


def _plant(compiled=None):
    p = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", speed_kmh=300.0)
    if compiled is not None:
        p.stepper = CoupledStepper(p.model, p.chain, p.h, p.model.p["slack_droppers"], compiled=compiled)
        p.reset()
    return p


def test_the_compiled_kernel_is_built_where_there_is_a_compiler():
    if not NEEDS_BUILD:
        pytest.skip("no C compiler on this machine: the numpy twin runs")
    if os.environ.get("PANTOCOSIM_PURE_PYTHON") == "1":
        assert kernel.IMPLEMENTATION == "python"
        return
    assert kernel.IMPLEMENTATION == "compiled", "pip install -e . should have built plant_server.models.fe._fekernel (setup.py)"


@NEEDS_COMPILED
def test_compiled_and_numpy_kernels_give_the_same_run():
    """2000 steps (0..167 m at 300 km/h: droppers going slack, the contact force 40 N std): the
    two kernels round differently, nothing else. Bounds far below what a trace shows (1e-3 N)."""
    a, b = _plant(True), _plant(False)
    worst_f = worst_u = 0.0
    slack_steps = 0
    for _ in range(2000):
        ya, yb = a.step([0.0]), b.step([0.0])
        worst_f = max(worst_f, abs(ya[2] - yb[2]))
        worst_u = max(worst_u, float(np.max(np.abs(a.stepper.u - b.stepper.u))))
        slack_steps += bool(a.stepper.slack.any())
    assert slack_steps > 100, "the run should exercise slack droppers"
    assert worst_f < 1e-6, f"contact force differs by {worst_f} N"
    assert worst_u < 1e-10, f"catenary displacement differs by {worst_u} m"


@NEEDS_COMPILED
@pytest.mark.parametrize("x", [0.05, 0.4, 100.3, 299.9, 599.5])
def test_predict_is_the_direct_solve_of_the_newmark_system(x):
    """u0 = S^-1 (M wm + K wk) and G = S^-1 g(x) as LAPACK's pbtrs gives them, at the ends of
    the model too (where G's window meets the first or last row)."""
    p = _plant(True)
    for _ in range(300):
        p.step([0.0])
    st, m = p.stepper, p.model
    k = st.kernel
    u, v, a = st.u.copy(), st.v.copy(), st.a.copy()
    gi, gv, _ = m.contact_vector(x)
    k.predict(u, v, a, gi, gv)
    cm, ck = k.cm, k.ck
    b = m.M @ (cm[0] * u + cm[1] * v + cm[2] * a) + m.K @ (ck[0] * u + ck[1] * v + ck[2] * a)
    rhs = np.zeros(m.n)
    rhs[gi] = gv
    u0, G = st.side.solve(b), st.side.solve(rhs)
    assert np.max(np.abs(k.u0 - u0)) <= 1e-12 * np.max(np.abs(u0))
    assert np.max(np.abs(k.G - G)) <= 1e-12 * np.max(np.abs(G))
    lo, hi = k.window
    assert hi - lo < m.n // 10, "G is computed on a window around the contact point"


def test_the_common_active_set_path_is_the_general_small_system():
    """solve_common (Schur complement, contact closed, droppers taut, no stop) and
    solve_small's pass in that set solve the same equations."""
    p = _plant()
    st = p.stepper
    for _ in range(50):
        p.step([0.0])
    assert st.on and not st.slack.any()
    x1 = p.speed.position(p.t + p.dt)
    gi, gv, h0 = p.model.contact_vector(x1)
    st.kernel.predict(st.u, st.v, st.a, gi, gv)
    a0, a1, a2, a3, a4, a5 = st.c
    q, qd, qdd = st.q, st.qd, st.qdd
    bq = p.forces(p.t + p.dt, 0.0) + st.Mp @ (a0 * q + a2 * qd + a3 * qdd) + st.Cp @ (a1 * q + a4 * qd + a5 * qdd)
    r = st.r_vec(0.1)
    fast = st.solve_common(bq, r, st.kernel.u0, st.kernel.G, gi, gv, h0)
    general = st.solve_small(st.side, st.Sp, bq, r, st.kernel.u0, st.kernel.G, gi, gv, h0)
    assert fast is not None
    np.testing.assert_allclose(fast[0], general[0], rtol=1e-12, atol=1e-15)
    assert abs(fast[1] - general[1]) <= 1e-10 * abs(general[1])


@NEEDS_COMPILED
def test_the_compiled_small_system_follows_the_python_one_through_the_stops():
    """_fesmall.c against step.py's Python small system, where the EN 50318 run does not go: a
    rolling head (thesis-2mass: two suspension units, a stop of ks/2 on each) pushed by its frame
    actuator onto its stops and off again, over a stitched catenary with slack droppers. Every
    active set (contact, slack droppers, each unit's stop side) the same at every step, the
    forces equal to rounding."""
    def plant(compiled):
        p = make_fe_plant(model="thesis-2mass", catenary="fe:SYT 15/15", catenary_params={"spans": 5},
                          speed_kmh=250.0, x0=60.0, actuator="frame")
        p.stepper = CoupledStepper(p.model, p.chain, p.h, p.model.p["slack_droppers"], compiled=compiled)
        p.reset()
        return p

    a, b = plant(True), plant(False)
    assert a.stepper.compiled_small and not b.stepper.compiled_small
    sides, worst_f, worst_stop = set(), 0.0, 0.0
    for k in range(1500):
        u = [400.0 if (k // 250) % 2 else -100.0]  # onto the stops and back, every 0.25 s
        ya, yb = a.step(u), b.step(u)
        sa, sb = a.stepper, b.stepper
        assert sa.on == sb.on and sa.sigma == sb.sigma and np.array_equal(sa.slack, sb.slack), f"step {k}"
        sides.add(sa.sigma)
        worst_f = max(worst_f, abs(ya[2] - yb[2]))
        worst_stop = max(worst_stop, abs(sa.f_stop - sb.f_stop))
        np.testing.assert_allclose(sa.q, sb.q, rtol=0, atol=1e-9)
    assert len(sides - {(0, 0)}) >= 1, f"the run should engage a stop (sides seen: {sides})"
    assert worst_f < 1e-6 and worst_stop < 1e-6, (worst_f, worst_stop)
    assert a.stepper.unconverged == b.stepper.unconverged == 0


def test_an_fe_model_is_sized_to_the_run():
    """Without catenary_params.spans the model covers the run's distance (issue: a 725 m run on
    10 spans of 60 m left the model at 601 m); the default stays where it covers the run."""
    from plant_server.models.speed import make_speed
    from plant_server.plants.fe import sized_spans

    v = make_speed(300.0, None, 0.0, 0.0)
    assert sized_spans(v, 0.0, 600.0 / (300 / 3.6), 60.0, 10) == 10      # EN 50318: 600 m, 10 spans
    assert sized_spans(v, 0.0, 725.0 / (300 / 3.6), 60.0, 10) == 13      # the thesis cases' 725 m
    profile = make_speed(None, [[0.0, 100.0], [10.0, 300.0]], 0.0, 0.0)  # accelerating: 555.6 m in 10 s
    assert sized_spans(profile, 0.0, 12.0, 60.0, 3) == math.ceil((555.6 + 2 * 300 / 3.6) / 60.0)
    with pytest.raises(ValueError, match="more than the FE plant's 100"):
        sized_spans(v, 0.0, 3600.0, 60.0, 10)
    # a run that ends 1.2 spans past the default model: the plant is built with 12 spans and the
    # contact point reaches the run's end on it
    x0 = 590.0
    duration = 80.0 / (300 / 3.6)
    p = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", speed_kmh=300.0, x0=x0, duration=duration)
    assert p.model.mesh.spans == 12
    steps = int(round(duration / p.dt))
    for _ in range(steps):
        y = p.step([0.0])
    assert y[0] == pytest.approx(670.0, abs=0.05) and y[2] > 0.0
    pinned = make_fe_plant(model="en50318-2mass", catenary="fe:en50318", speed_kmh=300.0,
                           catenary_params={"spans": 10}, duration=duration * 10)
    assert pinned.model.mesh.spans == 10  # given spans are the user's: kept (and checked as before)
