"""The air-spring actuator (thesis ch. 9): its transfer function as the plant integrates it,
the range and rate limits, the phase lag at the span-passing frequency, the augmented
linear model against python-control, and the describe() layout."""

import math

import msgpack
import numpy as np
import pytest
from scipy import signal

from plant_server.models.actuator import DEFAULTS, SPAN_PASSING_HZ_300_SYT1515, make_air_spring
from plant_server.models.pantograph.dynamics import rhs
from plant_server.plants.lumped import make_plant

FLAT = {"alpha": 0.0, "zigzag": 0.0}


def air_plant(model="thesis-2mass", **kw):
    kw.setdefault("catenary_params", FLAT)
    return make_plant(model=model, speed_kmh=250.0, actuator="air-spring", preload=60.0 if "thesis" in model
                      else None, **kw)


def run(plant, requests):
    """Rows of (actuator_force, actuator_request, saturated, rate_limited, act_valve) per step."""
    names = [n for n, _ in plant.measurements]
    idx = [names.index(n) for n in ("actuator_force", "actuator_request", "actuator_saturated",
                                    "actuator_rate_limited")]
    plant.reset()
    ia = plant.chain.n_plant_states
    rows = []
    for r in requests:
        y = plant.step([r])
        rows.append([y[i] for i in idx] + [plant.state[ia]])
    return np.array(rows)


def test_phase_lag_at_the_span_passing_frequency_is_the_thesis_figure():
    span = 65.0  # SYT 15/15 (data/catenaries.toml)
    f = (300.0 / 3.6) / span
    assert f == pytest.approx(1.282, abs=1e-3) and f == pytest.approx(SPAN_PASSING_HZ_300_SYT1515)
    act = air_plant().describe()["actuator"]
    _, h = signal.freqs(act["num"], act["den"], worN=[2 * math.pi * f])
    assert -np.angle(h[0]) == pytest.approx(0.6, abs=0.05)
    assert act["phase_lag_rad_at_1_28_hz"] == pytest.approx(-np.angle(h[0]), abs=1e-12)
    assert act["num"][0] / act["den"][-1] == pytest.approx(1.0)  # unit static gain
    assert act["poles_hz"] == pytest.approx([DEFAULTS["valve_hz"], DEFAULTS["bellows_hz"], DEFAULTS["bellows_hz"]])
    poles = np.roots(act["den"])
    assert sorted(np.abs(poles) / (2 * math.pi)) == pytest.approx(sorted(act["poles_hz"]))


def test_tf_and_state_space_are_the_same_system():
    act = make_air_spring(None, preload=60.0)
    ss = act.state_space()
    num, den = signal.ss2tf(np.array(ss["A"]), np.array(ss["B"]), np.array(ss["C"]), np.array(ss["D"]))
    n_ref, d_ref = act.tf()
    assert np.allclose(num[0, :-1] / den[0], 0.0, atol=1e-9 * n_ref[0])
    assert num[0, -1] / den[0] == pytest.approx(n_ref[0])
    assert np.allclose(den / den[0], d_ref, rtol=1e-12)


@pytest.mark.parametrize("amplitude", [20.0, -8.0])
def test_step_response_matches_scipy(amplitude):
    # below rate / p (26.5 N with the defaults) and inside the -10..100 N range: the linear TF exactly
    plant = air_plant(substeps=2)
    n = 1500
    rows = run(plant, [amplitude] * n)
    act = plant.describe()["actuator"]
    t = plant.dt * np.arange(n + 1)
    _, y = signal.step((act["num"], act["den"]), T=t)
    assert np.max(np.abs(rows[:, 0] - amplitude * y[1:])) < 1e-6 * abs(amplitude)
    assert not rows[:, 2].any() and not rows[:, 3].any()
    assert rows[-1, 0] == pytest.approx(amplitude, rel=1e-3)


def test_a_sine_inside_the_limits_is_linear():
    plant = air_plant()
    n = 3000
    t = plant.dt * np.arange(n)
    req = 45.0 - 45.0 * np.cos(2 * math.pi * 1.28 * t)  # 0..90 N, |r - v| < rate / p
    rows = run(plant, req)
    act = plant.describe()["actuator"]
    # the plant holds request k over [t_k, t_k+1): ZOH, compare with the exact ZOH discretisation
    _, y, _ = signal.lsim((act["num"], act["den"]), np.r_[req, req[-1]], np.r_[t, n * plant.dt], interp=False)
    assert np.max(np.abs(rows[:, 0] - y[1:])) < 1e-5
    assert not rows[:, 2].any() and not rows[:, 3].any()


def test_range_saturation_engages_only_beyond_the_range():
    plant = air_plant()
    lo, hi = plant.controls[0][2:]
    assert (lo, hi) == (-10.0, 100.0)  # 50..160 N total minus the 60 N preload
    rows = run(plant, [hi] * 800 + [250.0] * 2000 + [-60.0] * 2000 + [lo] * 500)
    at_hi, above, below, at_lo = rows[:800], rows[800:2800], rows[2800:4800], rows[4800:]
    # flagged while the controller asks for all there is: at (a controller clipping itself) or beyond
    assert at_hi[:, 2].all() and above[:, 2].all() and below[:, 2].all() and at_lo[:, 2].all()
    assert (above[:, 1] == hi).all() and (below[:, 1] == lo).all()  # the request as the valve sees it
    assert rows[:, 0].max() <= hi and rows[:, 0].min() >= lo
    assert above[-1, 0] == pytest.approx(hi) and below[-1, 0] == pytest.approx(lo)
    # a request that stays inside never saturates, even close to the limits, and the delivered
    # force is the linear response (no clipping)
    req = list(np.linspace(0.0, 95.0, 4000)) + [95.0] * 1000 + list(np.linspace(95.0, -9.0, 4000))
    plant = air_plant()
    rows = run(plant, req)
    assert not rows[:, 2].any() and not rows[:, 3].any()
    act = plant.describe()["actuator"]
    t = plant.dt * np.arange(len(req) + 1)
    _, y, _ = signal.lsim((act["num"], act["den"]), np.r_[req, req[-1]], t, interp=False)
    assert np.max(np.abs(rows[:, 0] - y[1:])) < 1e-5


def test_rate_limit_engages_only_beyond_its_limit():
    plant = air_plant()
    rate = plant.describe()["actuator"]["rate"]
    p = 2 * math.pi * DEFAULTS["valve_hz"]
    rows = run(plant, [90.0] * 1500)
    valve = rows[:, 4]
    slope = np.diff(np.r_[0.0, valve]) / plant.dt
    assert slope.max() == pytest.approx(rate, rel=1e-9)  # the valve slews at exactly the limit
    t_lin = (90.0 - rate / p) / rate  # the limit holds until |r - v| < rate / p
    k_lin = int(t_lin / plant.dt)
    assert valve[:k_lin - 1] == pytest.approx(rate * plant.dt * np.arange(1, k_lin), rel=1e-9)
    assert rows[:k_lin - 1, 3].all() and not rows[k_lin + 2:, 3].any()
    assert not rows[:, 2].any()  # inside the range throughout
    # with the limit lifted the same request is the linear response
    fast = run(air_plant(actuator_params={"rate": 1e12}), [90.0] * 1500)
    assert not fast[:, 3].any() and fast[:200, 0].max() > rows[:200, 0].max()


def _ss(lin, outputs=None):
    import control as ct
    A, B, C, D = (np.array(lin[k], dtype=float) for k in ("A", "B", "C", "D"))
    if outputs is not None:
        C, D = C[outputs], D[outputs]
    return ct.ss(A, B, C, D)


@pytest.mark.parametrize("model", ["thesis-2mass", "thesis-3mass", "en50318-2mass"])
def test_augmented_linear_model_equals_python_control_series(model):
    ct = pytest.importorskip("control")
    d = air_plant(model).describe()
    plant_lin, aug = d["linear"], d["linear_with_actuator"]
    assert plant_lin["actuator_included"] is False and aug["actuator_included"] is True
    assert plant_lin["inputs"] == ["actuator_force"] and aug["inputs"] == ["force"]
    assert aug["states"] == plant_lin["states"] + ["act_valve", "act_force", "act_force_rate"]
    assert aug["outputs"][:len(plant_lin["outputs"])] == plant_lin["outputs"]
    act = ct.tf(d["actuator"]["num"], d["actuator"]["den"])
    series = ct.series(act, _ss(plant_lin))
    mine = _ss(aug, list(range(len(plant_lin["outputs"]))))
    omega = 2 * math.pi * np.logspace(-2, 2, 300)
    s_j = 1j * omega  # each system evaluated at s = j omega (LTI.__call__, every control >= 0.10)
    h_ref = np.asarray(series(s_j, squeeze=False))
    h = np.asarray(mine(s_j, squeeze=False))
    scale = np.maximum(np.abs(h_ref), 1e-12 * np.abs(h_ref).max(axis=-1, keepdims=True) + 1e-300)
    assert np.max(np.abs(h - h_ref) / scale) < 1e-9
    # the actuator's own outputs: delivered = G(s) request, the request itself
    j = aug["outputs"].index("actuator_force")
    h_act = np.asarray(_ss(aug, [j])(s_j, squeeze=False)).ravel()
    assert np.max(np.abs(h_act - np.asarray(act(s_j, squeeze=False)).ravel())) < 1e-9


def test_augmented_model_matches_finite_differences_of_the_plant():
    plant = air_plant("thesis-3mass")
    chain, cat, speed = plant.chain, plant.catenary, plant.speed
    aug = plant.describe()["linear_with_actuator"]
    A, B = np.array(aug["A"]), np.array(aug["B"])
    n = chain.n_states
    assert A.shape == (n, n) and aug["states"] == list(chain.state_names)
    f = lambda s, u: np.array(rhs(0.3, list(s), u, chain, cat, speed))  # noqa: E731
    eps = 1e-7
    A_fd = np.column_stack([(f(eps * e, 0.0) - f(-eps * e, 0.0)) / (2 * eps) for e in np.eye(n)])
    B_fd = ((f(np.zeros(n), 1.0) - f(np.zeros(n), -1.0)) / 2.0)[:, None]
    assert A == pytest.approx(A_fd, rel=1e-6, abs=1e-6 * np.abs(A).max())
    assert B == pytest.approx(B_fd, rel=1e-9, abs=1e-12)


def test_describe_layout_and_measurements():
    plant = air_plant()
    d = plant.describe()
    assert msgpack.unpackb(msgpack.packb(d)) == d
    act = d["actuator"]
    for key in ("kind", "num", "den", "poles_hz", "lo", "hi", "rate"):
        assert key in act, key
    assert act["kind"] == "air-spring" and act["body"] == "frame" and act["request"] == "deviation"
    assert act["offset"] == 0.0  # u = 0 is the operating point: the request is a deviation from the preload
    assert (act["lo"], act["hi"]) == tuple(plant.controls[0][2:]) and act["range_total"] == [50.0, 160.0]
    assert act["preload"] == 60.0 and act["rate"] == DEFAULTS["rate"]
    assert d["linear_model"] == d["linear"]
    names = [n for n, _ in plant.measurements]
    ref = [n for n, _ in make_plant(model="thesis-2mass", speed_kmh=250.0).measurements]
    assert names == ref + ["actuator_force", "actuator_request", "actuator_saturated", "actuator_rate_limited"]
    y0 = plant.reset()
    assert y0[names.index("control_force")] == 0.0 and y0[names.index("actuator_saturated")] == 0.0
    # at 50 N preload the range is 0..110 N: the rest request 0 sits on the lower limit, not saturated
    low = make_plant(model="thesis-2mass", speed_kmh=250.0, actuator="air-spring", preload=50.0)
    assert low.controls[0][2:] == ("force", "N", 0.0, 110.0)[2:]
    low.reset()
    assert low.step([0.0])[names.index("actuator_saturated")] == 0.0
    assert low.step([-5.0])[names.index("actuator_saturated")] == 1.0
    for kind, lim in (("frame", 2000.0), ("head", 2000.0), ("none", 0.0)):  # without a declared bandwidth
        bw = {"actuator_params": {"bandwidth_hz": float("inf")}} if kind != "none" else {}
        dd = make_plant(model="thesis-2mass", speed_kmh=250.0, actuator=kind, **bw).describe()
        a = dd["actuator"]
        assert a["kind"] == kind and (a["lo"], a["hi"]) == (-lim, lim) and a["rate"] is None
        assert a["poles_hz"] == [] and a["den"] == [1.0] and a["num"] == ([0.0] if kind == "none" else [1.0])
        assert dd["linear_with_actuator"]["A"] == dd["linear"]["A"]


def test_actuator_params_override_and_errors():
    plant = air_plant(actuator_params={"valve_hz": 5.0, "hi": 150.0, "rate": 800.0})
    act = plant.describe()["actuator"]
    assert act["poles_hz"][0] == pytest.approx(5.0) and act["hi"] == 90.0 and act["rate"] == 800.0
    assert plant.controls[0][3] == 90.0
    with pytest.raises(ValueError, match="valve_hz"):
        air_plant(actuator_params={"valve": 5.0})
    with pytest.raises(ValueError, match="preload"):
        air_plant(actuator_params={"lo": 70.0})
    with pytest.raises(ValueError, match="air-spring"):
        make_plant(model="thesis-2mass", speed_kmh=250.0, actuator="frame", actuator_params={"rate": 1.0})
    with pytest.raises(ValueError, match="bellows_zeta"):
        air_plant(actuator_params={"bellows_zeta": 0.0})


def test_air_spring_runs_are_deterministic_and_start_at_rest():
    def once():
        plant = make_plant(model="thesis-2mass", catenary_params={"alpha": 0.4}, speed_kmh=300.0,
                           actuator="air-spring", substeps=2)
        rows = [plant.reset()]
        for k in range(500):
            rows.append(plant.step([30.0 * math.sin(0.01 * k)]))
        return rows
    a, b = once(), once()
    assert a == b
    plant = air_plant()
    assert plant.state[plant.chain.n_plant_states:] == [0.0, 0.0, 0.0]
    for _ in range(200):
        y = plant.step([0.0])
    names = [n for n, _ in plant.measurements]
    assert y[names.index("actuator_force")] == 0.0  # passive: the air spring holds the preload
    assert not plant.fast  # the actuator states take the generic path
