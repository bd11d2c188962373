"""The loss policies' own rules, asked of LossPolicy directly (no run): who is to blame for a
lost controller, and the deadline of a first answer. The policies in whole runs (abort, hold,
fallback, a stalled plant): test_blame.py, test_reliability.py, test_groups.py."""
import pytest

from plant_server.serving.loss import LossPolicy
from plant_server.serving.options import ServeOptions
from protocol import errors as E


def policy(others_wait: float = 0.0, *, anonymous: bool = False, **opts) -> LossPolicy:
    def never(*args, **kw):
        raise AssertionError("a rule asked here needs no WELCOME, no waiting and no hook")
    return LossPolicy(ServeOptions(n_steps=10, dt=0.001, **opts), [], None, anonymous=anonymous, fallback=None,
                      welcome=never, await_active=never, others_wait=lambda: others_wait, on_hold=never)


@pytest.mark.parametrize("quiet, others, who", [
    (1.2, 0.0, "plant"),        # the plant was quiet longer than the controller waits per STATE
    (0.8, 0.0, "controller"),
    (1.0, 0.0, "controller"),   # exactly the wait: the controller may still have had its STATE in time
    (1.2, 2.5, "controller"),   # a group's controller also waits for the other groups (SPEC §8)
    (3.6, 2.5, "plant"),
])
def test_blame_is_the_plant_only_when_it_was_quiet_longer_than_the_controller_waits(quiet, others, who):
    assert policy(others, step_deadline=1.0).blame(quiet) == (who, 1.0 + others)


def test_a_first_answer_gets_the_longer_of_the_start_and_step_deadlines():
    assert policy(step_deadline=1.0, start_deadline=60.0).first_deadline() == 60.0
    assert policy(step_deadline=90.0, start_deadline=60.0).first_deadline() == 90.0


def test_only_an_unproven_raw_peer_is_dropped_as_unproven():
    """Anything else is the run's loss policy's to decide: unproven_gone leaves it (and the
    lane, None here, untouched)."""
    class Peer:
        def __init__(self, proven):
            self.proven, self.displaced = proven, False
    closed = E.PeerClosed("closed")
    raw = policy(anonymous=True)
    assert raw.unproven_gone(None, Peer(proven=True), 5, closed) is False       # it answered once: a real loss
    assert policy().unproven_gone(None, Peer(proven=False), 5, closed) is False  # credentials: it was the controller
    assert raw.unproven_gone(None, Peer(proven=False), 5, E.PeerTimeout("silent")) is False  # held its place to the end
