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
@pytest.mark.parametrize("catenary, params, kd, head_scale", [("SYT 15/15", None, 0.03, 1.0),
                                                              ("analytic", UNDAMPED, 0.003, 0.1)])
def test_default_loop_margins_on_the_head_actuated_model(catenary, params, kd, head_scale):
    """The default's derivative gain comes from the plant through the ideal actuator's declared
    bandwidth (10 Hz, WELCOME's linear_with_actuator): the largest candidate whose loop (ZOH plant
    and low-pass at 1 ms, Tustin PID kp 0.1, ki 2, the head held by kz = the catenary's mean
    stiffness and cz = 2 x 0.5 sqrt(kz m_head)) is stable with max|S| <= 1.5; on the undamped
    analytic catenary no kd holds with the full head loop and the design weakens it (kz x 0.1).
    Checked here in state space, independently of the design's own code, the loop broken at the
    plant's input: stable and max|S| <= 1.5 (a modulus margin of 0.67: ct.stability_margins
    misreads this loop's many crossings near |L| = 1)."""
    p = make_plant(model="thesis-2mass", catenary=catenary, catenary_params=params, speed_kmh=250.0,
                   actuator="head")
    c = PIDIdeal()
    c.reset(welcome_for(p))
    k_mean, m_head = p.describe()["catenary"]["k_mean"], 7.2
    kz, cz = head_scale * k_mean, 2 * 0.5 * math.sqrt(head_scale * k_mean * m_head)
    assert (c.kp, c.ki, c.kd) == (0.1, 2.0, kd)
    assert c.kz == pytest.approx(kz, rel=1e-6) and c.cz == pytest.approx(cz, rel=1e-6)
    lw = p.describe()["linear_with_actuator"]
    A, B, C = (np.asarray(lw[k], float) for k in "ABC")
    assert lw["states"][-2:] == ["bw_force", "bw_force_rate"]
    rows = C[[lw["outputs"].index(n) for n in ("contact_force", "z_head", "vz_head")]]
    G = ct.sample_system(ct.ss(A, B, rows, np.zeros((3, 1))), TS, "zoh")
    s = ct.tf("s")
    N = 2 * math.pi * 100
    a = TS / 5.0  # z_mean' = (z - z_mean) / 5 s, forward Euler: z - z_mean = (q - 1) / (q - 1 + a) z_head
    hp = ct.tf([1.0, -1.0], [1.0, a - 1.0], TS)
    pid = ct.sample_system(0.1 + 2.0 / s + kd * N * s / (s + N), TS, "tustin")
    L = ct.series(G[0, 0], ct.ss(pid)) + ct.series(G[1, 0], ct.ss(kz * hp)) + cz * G[2, 0]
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
@pytest.mark.parametrize("head_loop", [{}, {"kz": 0.0, "cz": 0.0}], ids=["default", "force-only"])
def test_warm_start_is_bumpless(bandwidth_hz, head_loop):
    """After 1 s of pid-ideal, a fresh controller warm-started on the last 50 rows continues the
    control without a jump (the swap engineer passes history = recent [k, y...] rows). Without
    a bandwidth the measured applied force is the old PID's output and the force loop's state is
    rebuilt exactly; the head's mean position (tau_z 5 s) is the mean of the 50 rows, not the
    old one's, which moves the next step by kz dt/tau_z times their difference (< 0.01 N here).
    Through the 10 Hz low-pass the measurement is the delivered force, and the new PID continues
    from that (no bigger than a normal step), not from the old one's request."""
    p = make_plant(model="thesis-2mass", catenary="SYT 15/15", speed_kmh=250.0, actuator="head",
                   actuator_params={"bandwidth_hz": bandwidth_hz})
    w = welcome_for(p)
    a = PIDIdeal(**head_loop)
    a.reset(w)
    y, hist, us = run_with_history(p, a, 1000)
    b = PIDIdeal(**head_loop)
    b.reset(w)
    b.warm_start(1000, hist[-50:])
    ub, ua = b(1000, y)[0], a(1000, y)[0]
    u_last = hist[-1][1 + w.measurement_index("control_force")]
    if math.isinf(bandwidth_hz):
        assert ub == pytest.approx(ua, abs=1e-6 if head_loop else 1e-2)  # the force loop's state rebuilt exactly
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


@pytest.mark.parametrize("speed", [200.0, 300.0])
def test_pid_ideal_lowers_the_head_displacement_and_the_unfiltered_force(speed):
    """The thesis's ideal PID reduced the contact force's variation and the head's displacement
    both. A force loop alone carries the head along the constant-force path F_ref / k_s(x) and
    raised its peak-to-peak above passive (15.1 -> 16.7 mm at 200 km/h); the head held to its
    mean by kz = k_mean, cz = 2 x 0.5 sqrt(kz m_head) lowers it (measured 15.1 -> 12.4 mm at
    200 km/h, 18.2 -> 13.8 mm at 300 over 8 spans), with the std lower filtered and unfiltered."""
    from plant_server.analysis.summary import per_span
    p = plant("head", speed_kmh=speed, bandwidth_hz=10.0)
    names = [n for n, _ in p.measurements]
    span = p.describe()["catenary"]["span"]

    def head_pp(Y):
        idx, pp = per_span(Y[:, names.index("x")], Y[:, names.index("z_head")], span)
        idx, pp = np.asarray(idx), np.asarray(pp)
        return float(np.nanmax(pp[(idx >= 2) & (idx < 6)]))  # the evaluation window's spans

    Y0 = run(p, make_controller("passive"))[0]
    Y = run(p, make_controller("pid-ideal"))[0]
    assert head_pp(Y) <= 0.9 * head_pp(Y0)
    assert stats(p, Y)["std"] <= 0.85 * stats(p, Y0)["std"]
    assert stats(p, Y, filter_hz=None)["std"] <= 0.95 * stats(p, Y0, filter_hz=None)["std"]
