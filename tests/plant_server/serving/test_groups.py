"""One controller per channel group (pantograph), in one process on the memory transport:
each group's controller sees its own channels and model, the plant steps when every group has
answered, a loss is handled by the lost group's policy and blames that group only, and mixing a
controller for all channels with group controllers is refused. The plant is
examples/two_mass_springs.py: two independent mass-spring-dampers, so each group's columns of a
grouped run must be the run of its mass-spring alone (a truth from another code path)."""
from __future__ import annotations

import threading
import time

from mass_spring import MassSpring, PDController
from two_mass_springs import TwoMassSprings

from protocol import errors as E
from plant_server.commands.swap import request_swap
from plant_server.serving.options import RunFailed, RunOutcome, ScheduledSwap
from tests.plant_server.serving.serving_kit import Run, wait_until

N = 300


class CrashingPD(PDController):
    def __init__(self, crash_at: int, **kw):
        super().__init__(**kw)
        self.crash_at = crash_at

    def __call__(self, k, y):
        if k == self.crash_at:
            raise RuntimeError(f"crashed on purpose at step {k}")
        return super().__call__(k, y)


def grouped(n=N, **options) -> Run:
    return Run(n, options={"per_group": True, **options}, plant=TwoMassSprings())


def test_each_group_controller_sees_its_own_channels_and_model():
    run = grouped()
    lead, trail = run.controller("pd", PDController(), group="lead"), run.controller("pd", PDController(kp=50.0),
                                                                                       group="trail")
    assert isinstance(run.serve(), RunOutcome)
    for c, group, k in ((lead, "lead", 400.0), (trail, "trail", 250.0)):
        w = c.result.welcome
        assert w.group == group and [s.name for s in w.measurements] == ["x", "v"]
        assert [s.name for s in w.controls] == ["force"] and w.model["k"] == k
        assert w.hold_wait > 0  # another group's first answer may come first (SPEC §8)
        assert c.result.steps_answered == N
    assert run.rec.rows[0][3] == "lead=pd;trail=pd"  # the trace's one controller column
    assert [(s["group"], s["name"]) for s in run.server.timeline] == [("lead", "pd"), ("trail", "pd")]


def test_each_group_of_a_grouped_run_is_its_plant_run_alone():
    run = grouped()
    run.controller("pd-lead", PDController(), group="lead")
    run.controller("pd-trail", PDController(kp=50.0, kd=5.0), group="trail")
    assert isinstance(run.serve(), RunOutcome)
    for cols, plant, ctl in (((0, 1), MassSpring(), PDController()),
                             ((2, 3), MassSpring(k=250.0, x0=-0.03), PDController(kp=50.0, kd=5.0))):
        alone = Run(N, plant=plant)
        alone.controller("pd", ctl)
        assert isinstance(alone.serve(), RunOutcome)
        got = [([y[i] for i in cols], [u[cols[0] // 2]]) for _, y, u in run.trace()]
        assert got == [(y, u) for _, y, u in alone.trace()]  # bit for bit: the groups never mix


def test_a_controller_for_all_channels_and_group_controllers_do_not_mix():
    run = grouped()
    run.controller("pd", PDController(), group="lead")
    run.controller("pd", PDController(), group="trail")
    v1 = run.controller("v1")  # no group: it would answer every channel
    wrong = run.controller("x", PDController(), group="middle")
    assert isinstance(run.serve(), RunOutcome)
    assert isinstance(v1.error, E.Rejected) and "one controller per pantograph (groups lead, trail)" in str(v1.error)
    assert "--group" in str(v1.error)
    assert isinstance(wrong.error, E.Rejected) and "no group 'middle'; its groups are lead, trail" in str(wrong.error)
    whole = Run(50, plant=TwoMassSprings())  # one controller for all channels: a group is refused
    one = whole.controller("all", _All())
    late = whole.controller("g", PDController(), group="lead", standby=True)
    assert isinstance(whole.serve(), RunOutcome)
    assert [s.name for s in one.result.welcome.measurements] == ["lead.x", "lead.v", "trail.x", "trail.v"]
    assert one.result.welcome.group is None and isinstance(late.error, E.Rejected)
    assert "one controller for all channels" in str(late.error)


def test_a_group_on_a_plant_without_groups_is_refused():
    run = Run(50, plant=MassSpring())
    run.controller("pd", PDController())
    g = run.controller("g", PDController(), group="lead", standby=True)
    assert isinstance(run.serve(), RunOutcome)
    assert isinstance(g.error, E.Rejected) and "no channel groups" in str(g.error)


class _All:
    """One controller for both mass-springs, by their full names."""

    def reset(self, welcome):
        self.ix = [welcome.measurement_index(f"{g}.x") for g in ("lead", "trail")]

    def __call__(self, k, y):
        return [-100.0 * y[i] for i in self.ix]


def test_abort_blames_the_lost_group_only():
    run = grouped(on_controller_loss="abort")
    lead = run.controller("pd-lead", PDController(), group="lead")
    run.controller("pd-trail", CrashingPD(120), group="trail")
    failed = run.serve()
    assert isinstance(failed, RunFailed) and failed.step == 120
    assert "controller 'pd-trail' of group 'trail' lost at step 120" in failed.message
    assert "pd-lead" not in failed.message and failed.group == "trail"
    lost = [e for e in run.rec.events if e["event"] == "controller_lost"]
    assert [(e["group"], e["name"]) for e in lost] == [("trail", "pd-trail")]
    assert not [e for e in run.rec.events if e["event"] == "controller_dropped"]
    assert lead.error is None or not isinstance(lead.error, E.RemoteProtocolError)


def test_fallback_replaces_the_lost_group_and_the_other_answers_on():
    run = Run(N, options={"per_group": True, "on_controller_loss": "fallback"}, plant=TwoMassSprings(),
              fallback=PDController(kp=10.0, kd=1.0))
    lead = run.controller("pd-lead", PDController(), group="lead")
    run.controller("pd-trail", CrashingPD(120), group="trail")
    outcome = run.serve()
    assert isinstance(outcome, RunOutcome), outcome
    assert lead.result.steps_answered == N and lead.result.bye.reason == "finished"
    fb = run.rec.first("fallback")
    assert fb["group"] == "trail" and fb["lost"] == "pd-trail" and fb["step"] == 120
    assert run.rec.rows[120][3] == "lead=pd-lead;trail=fallback:pdcontroller"
    segs = [(s["group"], s["name"], s["from_step"], s["to_step"]) for s in outcome.controllers]
    assert segs == [("lead", "pd-lead", 0, N - 1), ("trail", "pd-trail", 0, 119),
                    ("trail", "fallback:pdcontroller", 120, N - 1)]


def test_hold_waits_for_the_lost_group_and_keeps_the_other_controller():
    run = grouped(on_controller_loss="hold")
    lead = run.controller("pd-lead", PDController(), group="lead")
    run.controller("pd-trail", CrashingPD(120), group="trail")
    run.rec.hooks["hold"] = lambda f: run.controller("pd-trail-2", PDController(), group="trail")
    outcome = run.serve()
    assert isinstance(outcome, RunOutcome), outcome
    hold, resume = run.rec.first("hold"), run.rec.first("resume")
    assert (hold["group"], hold["lost"], hold["step"]) == ("trail", "pd-trail", 120)
    assert (resume["group"], resume["name"], resume["step"]) == ("trail", "pd-trail-2", 120)
    assert lead.result.steps_answered == N  # step 120 once: its answer was kept through the hold
    assert [k for k, *_ in run.rec.rows] == list(range(N))


def test_a_scheduled_swap_changes_one_group_only():
    run = grouped(swaps=(ScheduledSwap(150, "soft", "trail"),))
    lead = run.controller("pd", PDController(), group="lead")
    run.controller("pd", PDController(), group="trail")
    run.controller("soft", PDController(kp=20.0), group="trail", standby=True)
    outcome = run.serve()
    assert isinstance(outcome, RunOutcome), outcome
    sw = run.rec.first("swap")
    assert (sw["group"], sw["to"], sw["previous"], sw["effective_step"]) == ("trail", "soft", "pd", 150)
    assert run.rec.rows[149][3] == "lead=pd;trail=pd" and run.rec.rows[150][3] == "lead=pd;trail=soft"
    assert lead.result.steps_answered == N


def test_a_live_swap_names_its_group():
    run = grouped(n=20000)
    run.controller("pd", PDController(), group="lead")
    run.controller("pd", PDController(), group="trail")
    run.controller("soft", PDController(kp=20.0), group="trail", standby=True)
    answers = {}

    def ask():
        wait_until(lambda: len(run.rec.rows) > 10, "the run's first steps")
        answers["none"] = request_swap(run.address, "soft", timeout=10)
        answers["lead"] = request_swap(run.address, "soft", timeout=10, group="lead")
        answers["trail"] = request_swap(run.address, "soft", timeout=10, group="trail")
    t = threading.Thread(target=ask)
    t.start()
    outcome = run.serve()
    t.join(10)
    assert isinstance(outcome, RunOutcome), outcome
    assert not answers["none"].ok and "say which group's controller to swap (--group)" in answers["none"].reason
    assert not answers["lead"].ok and "no controller named 'soft' is connected" in answers["lead"].reason
    assert answers["trail"].ok and run.rec.first("swap")["group"] == "trail"


def test_the_other_groups_controller_waits_through_a_hold():
    """While trail's controller is held for, lead's has answered and waits for its next STATE:
    longer than its step deadline, within WELCOME's hold_wait (SPEC §8)."""
    run = grouped(on_controller_loss="hold", step_deadline=0.5, hold_timeout=10.0, start_deadline=0.5)
    lead = run.controller("pd-lead", PDController(), group="lead")
    run.controller("pd-trail", CrashingPD(60), group="trail")
    run.rec.hooks["hold"] = lambda f: (time.sleep(1.5), run.controller("pd-trail-2", PDController(), group="trail"))
    outcome = run.serve()
    assert isinstance(outcome, RunOutcome), outcome
    assert lead.error is None and lead.result.steps_answered == N
    assert not [e for e in run.rec.events if e["event"] == "controller_lost" and e["group"] == "lead"]


def test_a_shadow_and_a_takeover_belong_to_their_group():
    run = grouped(n=2000)
    lead = run.controller("pd", PDController(), group="lead")
    run.controller("pd", PDController(), group="trail")
    run.controller("ab", PDController(kp=20.0), group="trail", shadow=True)
    started = threading.Event()

    def take_over():
        wait_until(lambda: len(run.rec.rows) > 500, "the run's first steps")
        run.controller("new", PDController(kp=30.0), group="trail", takeover=True)
        started.set()
    threading.Thread(target=take_over, daemon=True).start()
    outcome = run.serve()
    assert isinstance(outcome, RunOutcome), outcome
    assert started.is_set() and lead.result.steps_answered == 2000
    assert {name for _, name, _ in run.rec.shadows} == {"trail.ab"}  # recorded under its group
    k0, _, u0 = run.rec.shadows[0]  # a row of every control, NaN for the lead's (not asked)
    assert u0[0] != u0[0] and u0[1] == -20.0 * run.rec.rows[k0][1][2] - 20.0 * run.rec.rows[k0][1][3]
    sw = run.rec.first("swap")
    assert (sw["group"], sw["to"], sw["previous"]) == ("trail", "new", "pd")
    k = sw["effective_step"]
    assert run.rec.rows[k - 1][3] == "lead=pd;trail=pd" and run.rec.rows[k][3] == "lead=pd;trail=new"
