"""Shadows never set the pace (issue 14, item 1): a shadow that answers after 0.5 s, or never,
is dropped once it falls `run.shadow_lag` steps behind (an event says so), which a loop that
waited for it could never let happen; the run completes and nothing blames the good
controller. How much a shadow costs the loop is measured in bench/shadow_cost.py. Real plant and controller processes over TCP."""
from __future__ import annotations

from pathlib import Path

import pytest

from tests.kit import LOAD_SLACK
from tests.plant_server.run_kit import controller, events, serve, summary

pytestmark = pytest.mark.processes

LAGGARD = Path(__file__).parent / "laggard.py"
STEPS = 8000


def _run(tmp_path: Path, shadow: str | None, *sets: str):
    out = tmp_path / (shadow or "alone")
    plant, ep = serve(out, "--set", f"run.duration={STEPS / 1000}", *sets)
    procs = []
    if shadow:
        procs.append(controller(f"{LAGGARD}:{shadow}", ep, "--name", "laggard", "--shadow"))
    procs.append(controller("passive", ep))
    try:
        code = plant.wait(120 + LOAD_SLACK)
        err = plant.stderr.read()
    finally:
        for p in procs + [plant]:
            p.kill()
    return code, err, out


@pytest.mark.parametrize("shadow", ["Slow", "Silent"])
def test_a_laggard_shadow_is_dropped_and_never_slows_the_run(tmp_path, shadow):
    """A shadow that answers every 0.5 s (or never) falls more than run.shadow_lag steps behind
    and is dropped: the loop never waited for it (waiting, it could not fall behind; 8000 steps
    would take 4000 s), on any load. What a shadow costs the loop: bench/shadow_cost.py."""
    code, err, out = _run(tmp_path, shadow)
    assert code == 0, err  # the run completes (a silent shadow used to abort it)
    s = summary(out)
    assert s["complete"] and s["steps"] == STEPS
    ev = events(out)
    dropped = [e for e in ev if e["event"] == "controller_dropped" and e["name"] == "laggard"]
    assert dropped and "run.shadow_lag" in dropped[0]["error"], ev
    assert dropped[0]["behind"] > 100  # the default lag: it fell that far behind first
    assert not [e for e in ev if e["event"] == "controller_lost"]
    assert "passive" not in dropped[0]["error"] and "'passive'" not in err


def test_a_shadow_within_its_lag_is_kept_and_its_late_answers_counted(tmp_path):
    code, err, out = _run(tmp_path, "Slow", "--set", "run.shadow_lag=100000")
    # with a lag that allows it, even the slow one is never dropped: its answers are late
    assert code == 0, err
    ev = events(out)
    assert not [e for e in ev if e["event"] == "controller_dropped"]
    stats = [e for e in ev if e["event"] == "shadow_stats" and e["name"] == "laggard"]
    assert stats and stats[0]["late"] >= 1 and stats[0]["answered"] >= 1
