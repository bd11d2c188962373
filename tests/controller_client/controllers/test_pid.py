"""pid-ideal: the discrete PID against python-control's Tustin PID, anti-windup, rate limit,
bumpless warm start, the loop margins of the default gains, and the performance target."""
import math

import numpy as np
import pytest

import control as ct
from tests.controller_client.ctl_helpers import plant, run, run_with_history, stats, welcome_for
from controller_client.controllers import make_controller
from controller_client.controllers.pid import DiscretePID, PIDIdeal
from controller_client.design.model import DesignError, linear_plant
from plant_server.plants.lumped import make_plant

TS = 1e-3
GAINS = dict(Kp=20.0, Ki=200.0, Kd=0.3, N=2 * math.pi * 100)  # for the discretisation checks
UNDAMPED = {"k0": 2000.0, "alpha": 0.3, "span": 65.0}  # analytic catenary without its damper


def tustin_pid(kd: float | None = None):
    s = ct.tf("s")
    g = {**GAINS, "Kd": GAINS["Kd"] if kd is None else kd}
    return ct.sample_system(g["Kp"] + g["Ki"] / s + g["Kd"] * g["N"] * s / (s + g["N"]), TS, "tustin")


def test_unsaturated_pid_equals_sample_system_tustin():
    e = np.random.default_rng(1).normal(size=2000)
    pid = DiscretePID(**GAINS, Ts=TS)
    u = np.array([pid.step(ei, 0.0) for ei in e])  # r = e, y = 0
    ref = ct.forced_response(tustin_pid(), U=e).outputs
    assert np.max(np.abs(u - ref)) <= 1e-9 * np.max(np.abs(ref))  # the notes found 7e-12


def test_derivative_on_the_measurement():
    rng = np.random.default_rng(2)
    r, y = rng.normal(size=1000), rng.normal(size=1000)
    pid = DiscretePID(**GAINS, Ts=TS, d_on_meas=True)
    u = np.array([pid.step(ri, yi) for ri, yi in zip(r, y)])
    s = ct.tf("s")
    g = GAINS
    pi = ct.sample_system(g["Kp"] + g["Ki"] / s, TS, "tustin")
    d = ct.sample_system(g["Kd"] * g["N"] * s / (s + g["N"]), TS, "tustin")
    ref = ct.forced_response(pi, U=r - y).outputs - ct.forced_response(d, U=y).outputs
    assert np.max(np.abs(u - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_back_calculation_keeps_the_integrator_bounded():
    def drive(Kb):
        pid = DiscretePID(**GAINS, Ts=TS, u_min=-100.0, u_max=100.0, Kb=Kb)
        out = [pid.step(50.0, 0.0) for _ in range(3000)]  # 3 s of an error the limit cannot cure
        integ = pid.I
        back = [pid.step(-1.0, 0.0) for _ in range(200)]  # then the error reverses
        return out, integ, back
    out, integ, back = drive(None)
    assert max(out) == 100.0 and abs(integ) < 200.0  # bounded (about u_max - Kp e)
    assert back[5] < 0.0  # leaves saturation within a few steps
    _, integ_wound, back_wound = drive(0.0)  # no anti-windup: winds up
    assert integ_wound > 20_000 and back_wound[-1] == 100.0


def test_rate_limit():
    pid = DiscretePID(**GAINS, Ts=TS, u_min=-1e4, u_max=1e4, du_max=500.0)
    u = [pid.step(100.0, 0.0) for _ in range(100)]
    assert np.max(np.abs(np.diff([0.0] + u))) <= 500.0 * TS + 1e-12


@pytest.mark.filterwarnings("ignore:stability_margins")
@pytest.mark.parametrize("catenary, params, kd", [("SYT 15/15", None, 0.03), ("analytic", UNDAMPED, 0.01)])
def test_default_loop_margins_on_the_head_actuated_model(catenary, params, kd):
    """The default's derivative gain comes from the plant through the ideal actuator's declared
    bandwidth (10 Hz, WELCOME's linear_with_actuator): the largest candidate whose loop (ZOH plant
    and low-pass at 1 ms, Tustin PID kp 0.1, ki 2) is stable with max|S| <= 1.5. Checked here in
    state space, independently of the design's own code: stable and max|S| <= 1.5 (a modulus margin of 0.67: ct.stability_margins misreads this loop's many
    crossings near |L| = 1)."""
    p = make_plant(model="thesis-2mass", catenary=catenary, catenary_params=params, speed_kmh=250.0,
                   actuator="head")
    c = PIDIdeal()
    c.reset(welcome_for(p))
    assert (c.kp, c.ki, c.kd) == (0.1, 2.0, kd)
    lw = p.describe()["linear_with_actuator"]
    A, B, C = (np.asarray(lw[k], float) for k in "ABC")
    assert lw["states"][-2:] == ["bw_force", "bw_force_rate"]
    cf = C[lw["outputs"].index("contact_force")]
    G = ct.sample_system(ct.ss(A, B, cf[None, :], 0), TS, "zoh")
    s = ct.tf("s")
    N = 2 * math.pi * 100
    pid = ct.ss(ct.sample_system(0.1 + 2.0 / s + kd * N * s / (s + N), TS, "tustin"))
    L = ct.series(pid, G)
    assert np.max(np.abs(np.linalg.eigvals(ct.feedback(L, 1).A))) < 1.0
    w = np.logspace(-1, np.log10(0.999 * math.pi / TS), 2000)
    Lw = np.asarray(L(np.exp(1j * w * TS))).reshape(-1)
    assert np.max(1 / np.abs(1 + Lw)) <= 1.5  # max |S|: gain margins beyond x3 and /1.7, phase margin beyond 39 deg


def test_the_old_derivative_is_unstable_on_the_damped_catenary():
    lp = linear_plant(plant("head").describe())
    cf = lp.output_row("contact_force")[0]
    G = ct.sample_system(ct.ss(lp.A, lp.B, cf[None, :], 0), TS, "zoh")
    assert np.max(np.abs(ct.feedback(tustin_pid(0.3) * G, 1).poles())) > 1.0


def test_a_default_pid_on_the_3mass_model_at_the_head():
    """Before the contact link (issue 22 item 1) the head sat on the contact spring against the
    modal catenary mass, a 14.7 Hz mode with the contact damper only, and no loop through the
    10 Hz bandwidth was stable. The head now reaches the modal mass through the wire's local
    stiffness and damper: the design finds a stable loop, and a loop that is not stable on the
    old 2-mass head (kp 2, ki 40) is still refused."""
    c = PIDIdeal()
    c.reset(welcome_for(plant("head", model="thesis-3mass", bandwidth_hz=10.0)))
    assert c.kd is not None and math.isfinite(c.kd)
    with pytest.raises(DesignError, match="give kd"):
        PIDIdeal(kp=2.0, ki=40.0).reset(welcome_for(plant("head", bandwidth_hz=10.0)))


def test_reference_from_model_or_first_samples():
    p = plant("head")
    w = welcome_for(p)
    c = PIDIdeal()
    c.reset(w)
    assert c.f_ref == pytest.approx(w.model["static_contact_force"])
    c = PIDIdeal(f_ref=110.0)
    c.reset(w)
    assert c.f_ref == 110.0
    w2 = welcome_for(p, model={k: v for k, v in w.model.items() if k != "static_contact_force"})
    c = PIDIdeal(ref_samples=50)
    c.reset(w2)
    y = p.reset()
    fs = []
    for k in range(60):
        if k < 50:
            fs.append(y[w.measurement_index("contact_force")])  # the 50 samples it learns from
        u = c(k, y)
        if k < 49:
            assert u == [0.0]
        y = p.step(u)
    assert c.f_ref == pytest.approx(np.mean(fs))


@pytest.mark.parametrize("bandwidth_hz", [math.inf, 10.0])
def test_warm_start_is_bumpless(bandwidth_hz):
    """After 1 s of pid-ideal, a fresh controller warm-started on the last 50 rows continues the
    control without a jump (the swap engineer passes history = recent [k, y...] rows). Without
    a bandwidth the measured applied force is the old PID's output and its state is rebuilt
    exactly; through the 10 Hz low-pass the measurement is the delivered force, and the new
    PID continues from that (no bigger than a normal step), not from the old one's request."""
    p = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="head",
                   actuator_params={"bandwidth_hz": bandwidth_hz})
    w = welcome_for(p)
    a = PIDIdeal()
    a.reset(w)
    y, hist, us = run_with_history(p, a, 1000)
    b = PIDIdeal()
    b.reset(w)
    b.warm_start(1000, hist[-50:])
    ub, ua = b(1000, y)[0], a(1000, y)[0]
    u_last = hist[-1][1 + w.measurement_index("control_force")]
    if math.isinf(bandwidth_hz):
        assert ub == pytest.approx(ua, abs=1e-6)  # the same PID: its state reconstructed exactly
        assert u_last == us[-1]
    assert abs(ub - u_last) <= np.max(np.abs(np.diff(us[-200:])))  # no bigger than a normal step


def test_saturates_to_the_control_limits():
    p = plant("head")
    c = make_controller("pid-ideal", {"f_ref": 1e6})
    c.reset(welcome_for(p))
    assert c(0, p.reset()) == [2000.0]


def test_pid_ideal_lowers_the_std_with_force_the_filter_sees():
    """2-mass, SYT 15/15, 250 km/h, force at the head through the 10 Hz bandwidth: a lower std
    than passive (measured -16 % over 8 spans, scenarios/study/fronts.toml), with the control
    force's variation mostly below the 20 Hz analysis filter and never at the +-2000 N limit
    (the former kp 20, ki 200 without a bandwidth: 90 % with 91-93 % of its power above 20 Hz)."""
    from plant_server.analysis.effort import hf_share_pct
    p = plant("head", bandwidth_hz=10.0)
    s0 = stats(p, run(p, make_controller("passive"))[0])
    Y, U = run(p, make_controller("pid-ideal"))
    s = stats(p, Y)
    assert s["std"] <= 0.95 * s0["std"]
    assert s["loss_pct"] <= s0["loss_pct"]
    U = np.asarray(U, float).reshape(-1)
    assert np.all(np.isfinite(U)) and np.max(np.abs(U)) < 2000.0
    delivered = Y[:, [n for n, _ in p.measurements].index("control_force")]  # through the low-pass
    t = np.arange(delivered.size) * TS
    assert hf_share_pct(t, delivered, t >= 1.0, 20.0) < 30.0
