"""The serving loop's logic in one process, on the memory transport: a run, scheduled and admin
swaps, a takeover, hold (the vacancy and who may fill it), fallback, abort and shadows. Each test
takes milliseconds; test_reliability.py does the same things with real processes and sockets."""

import pytest
from tests.plant_server.serving.serving_kit import Gain, Run, admin_asks_at, swap_result, uninterrupted, wait_until

from controller_client.controller import Controller, WarmStart
from plant_server.plants.base import Plant
from plant_server.serving.options import RunFailed, RunOutcome, RunRecorder, ScheduledSwap
from protocol import errors as E
from protocol.messages import SwapResult

N = 200


@pytest.fixture(scope="module")
def reference():
    return uninterrupted(N)


def test_the_stand_ins_keep_the_contracts():
    run = Run(N)
    assert isinstance(run.plant, Plant) and isinstance(run.rec, RunRecorder)
    assert isinstance(Gain(), Controller) and isinstance(Gain(), WarmStart)
    run.listener.close()


def test_a_run_answers_every_step_once_in_order(reference):
    run = Run(N)
    a = run.controller("a")
    outcome = run.serve()
    assert isinstance(outcome, RunOutcome) and outcome.steps == N
    assert [k for k, *_ in reference] == list(range(N))
    assert run.trace() == reference and a.controller.steps == list(range(N))
    assert outcome.controllers == [{"name": "a", "from_step": 0, "to_step": N - 1}]
    assert a.result.steps_answered == N and a.result.bye.reason == "finished"
    assert run.rec.kinds()[:2] == ["listening", "connected"]


def test_a_scheduled_swap_hands_over_at_its_step_with_the_recent_past(reference):
    run = Run(N, {"swaps": (ScheduledSwap(50, "b"),), "wait_for": ("a", "b"), "history": 10})
    a, b = run.controller("a"), run.controller("b", standby=True)
    outcome = run.serve()
    assert outcome.controllers == [{"name": "a", "from_step": 0, "to_step": 49},
                                   {"name": "b", "from_step": 50, "to_step": N - 1}]
    assert a.controller.steps == list(range(50)) and b.controller.steps == list(range(50, N))
    assert run.trace() == reference  # bumpless: the same trace as one controller
    (k, history), = b.controller.warm
    assert k == 50 and [row[0] for row in history] == list(range(40, 50))
    assert [list(row[1:]) for row in history] == [y for _, y, _ in reference[40:50]]  # the measured rows
    assert [r[3] for r in run.rec.rows] == ["a"] * 50 + ["b"] * (N - 50)
    swap = run.rec.first("swap")
    assert swap["requested_by"] == "scenario" and swap["effective_step"] == 50 and swap["previous"] == "a"
    assert a.result.bye.reason == b.result.bye.reason == "finished"  # a stays, standby, until the end


def test_an_admin_swap_takes_effect_at_the_next_step_boundary():
    box = {}
    run = Run(N, {"wait_for": ("a", "b")})
    run.controller("a", Gain(hold_at={100: admin_asks_at(run, "b", box)}))  # applies at step 101
    run.controller("b", standby=True)
    outcome = run.serve()
    assert swap_result(box) == SwapResult(True, "b", None, 101)
    assert [(c["name"], c["from_step"]) for c in outcome.controllers] == [("a", 0), ("b", 101)]
    assert "swap_requested" in run.rec.kinds() and run.rec.first("swap")["requested_by"] == "admin 'ops'"


def test_an_admin_swap_to_nobody_is_refused_and_the_run_goes_on():
    box = {}
    run = Run(N)
    run.controller("a", Gain(hold_at={100: admin_asks_at(run, "nobody", box)}))
    outcome = run.serve()
    got = swap_result(box)
    assert got.ok is False and "no controller named 'nobody'" in got.reason
    assert outcome.steps == N and [c["name"] for c in outcome.controllers] == ["a"]


def test_a_takeover_becomes_active_at_a_step_boundary_and_loses_no_step(reference):
    def at_step_60():  # the takeover arrives while a answers step 60: it is active from step 61
        run.controller("t", takeover=True)
        wait_until(lambda: run.server.roster.inbox, "the takeover's arrival")

    run = Run(N)
    run.controller("a", Gain(hold_at={60: at_step_60}))
    outcome = run.serve()
    assert [(c["name"], c["from_step"]) for c in outcome.controllers] == [("a", 0), ("t", 61)]
    assert run.trace() == reference


def test_hold_opens_the_vacancy_at_the_lost_step_and_the_same_name_fills_it(reference):
    run = Run(N, {"on_controller_loss": "hold"})
    first = run.controller("a", Gain(crash_at=30))
    run.rec.hooks["hold"] = lambda f: run.controller("a")  # the same name rejoins
    outcome = run.serve()
    second = run.clients[1]
    assert isinstance(outcome, RunOutcome) and run.trace() == reference  # no step lost or repeated
    assert isinstance(first.error, RuntimeError) and first.controller.steps == list(range(30))
    assert second.result.welcome.start_step == 30 and second.controller.steps == list(range(30, N))
    lost, hold, resume = (run.rec.first(k) for k in ("controller_lost", "hold", "resume"))
    assert lost["step"] == hold["step"] == resume["step"] == 30 and lost["error_code"] == "peer-error"
    assert "crashed on purpose" in lost["error"]
    assert outcome.controllers == [{"name": "a", "from_step": 0, "to_step": 29},
                                   {"name": "a", "from_step": 30, "to_step": N - 1}]


def test_only_one_controller_fills_a_vacancy_the_others_are_told_busy():
    run = Run(N, {"on_controller_loss": "hold"})
    run.controller("a", Gain(crash_at=30))
    run.rec.hooks["hold"] = lambda f: [run.controller(name) for name in ("b", "c", "d")]
    outcome = run.serve()
    joined = [c for c in run.clients[1:] if c.result is not None]
    refused = [c for c in run.clients[1:] if c.error is not None]
    assert len(joined) == 1 and joined[0].result.steps_answered == N - 30
    assert len(refused) == 2 and all(isinstance(c.error, E.Rejected) and "[busy]" in str(c.error) for c in refused)
    assert [c["name"] for c in outcome.controllers] == ["a", joined[0].name]


def test_hold_gives_up_after_its_timeout_naming_the_lost_controller():
    run = Run(N, {"on_controller_loss": "hold", "hold_timeout": 0.05})
    run.controller("a", Gain(crash_at=30))
    failed = run.serve()
    assert isinstance(failed, RunFailed) and failed.step == 30
    assert "controller 'a' lost at step 30" in str(failed) and "no controller came back" in str(failed)


def test_fallback_answers_the_lost_step_itself(reference):
    run = Run(N, {"on_controller_loss": "fallback"}, fallback=Gain())
    run.controller("a", Gain(crash_at=30))
    outcome = run.serve()
    assert run.trace() == reference
    assert outcome.controllers == [{"name": "a", "from_step": 0, "to_step": 29},
                                   {"name": "fallback:gain", "from_step": 30, "to_step": N - 1}]
    assert run.rec.first("fallback") == {"event": "fallback", "lost": "a", "to": "fallback:gain", "step": 30}


def test_abort_fails_the_run_at_the_lost_step_and_the_rows_stop_before_it():
    run = Run(N)
    run.controller("a", Gain(crash_at=30))
    failed = run.serve()
    assert isinstance(failed, RunFailed) and failed.step == 30 and "[peer-error]" in str(failed)
    assert [r[0] for r in run.rec.rows] == list(range(30))


def test_a_shadow_answers_every_step_on_the_record_only(reference):
    run = Run(N, {"wait_for": ("a", "s")})
    run.controller("a")
    s = run.controller("s", Gain(bias=1.0), standby=True, shadow=True)
    run.serve()
    assert run.trace() == reference  # the shadow's answers are never applied
    assert [(k, name) for k, name, _ in run.rec.shadows] == [(k, "s") for k in range(N)]
    assert [u for *_, u in run.rec.shadows] == [[u[0] + 1.0] for _, _, u in reference]
    assert s.result.steps_answered == N


def test_a_shadow_that_breaks_is_dropped_and_the_run_goes_on(reference):
    run = Run(N, {"wait_for": ("a", "s")})
    run.controller("a")
    run.controller("s", Gain(crash_at=10), standby=True, shadow=True)
    outcome = run.serve()
    assert run.trace() == reference and outcome.controllers[0]["to_step"] == N - 1
    assert [k for k, *_ in run.rec.shadows] == list(range(10))
    dropped = run.rec.first("controller_dropped")
    # noticed by the loop a few steps later (the shadow answers on its own thread); the error names step 10
    assert dropped["name"] == "s" and dropped["step"] >= 10 and "step 10" in dropped["error"]
    assert "controller_lost" not in run.rec.kinds()


class Answers(Gain):
    """Gain, but answers `bad` at step 5."""

    def __init__(self, bad):
        super().__init__()
        self.bad = bad

    def __call__(self, k, y):
        return self.bad if k == 5 else super().__call__(k, y)


@pytest.mark.parametrize("bad", [[float("nan")], [0.0, 0.0], []], ids=["non-finite", "two", "none"])
def test_a_controller_that_answers_wrong_is_stopped_on_its_side_and_named(bad):
    run = Run(N)
    c = run.controller("a", Answers(bad))
    failed = run.serve()
    assert isinstance(c.error, E.LocalProtocolError) and c.error.step == 5
    assert f"controller 'a' returned {bad!r} for step 5: it must return 1 finite value(s)" in str(c.error)
    assert isinstance(failed, RunFailed) and failed.step == 5 and "[peer-error]" in str(failed)
    assert [r[0] for r in run.rec.rows] == list(range(5))  # nothing of the bad answer reached the plant


@pytest.mark.parametrize("policy", ["hold", "fallback"])
def test_a_shadow_gets_every_step_once_across_a_loss(policy):
    run = Run(N, {"wait_for": ("a", "s"), "on_controller_loss": policy}, fallback=Gain() if policy == "fallback" else None)
    run.controller("a", Gain(crash_at=30))
    run.controller("s", Gain(bias=1.0), shadow=True)
    if policy == "hold":
        run.rec.hooks["hold"] = lambda f: run.controller("a")
    outcome = run.serve()
    assert outcome.steps == N and "controller_dropped" not in run.rec.kinds(), run.rec.events
    assert [k for k, name, _ in run.rec.shadows if name == "s"] == list(range(N))  # step 30 once, not twice or never
