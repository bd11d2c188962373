"""Real-time pacing (plant_server/serving/pacing.py) on a fake clock: an absolute schedule (no
drift), sleep then spin, lateness and overruns; then two real runs paced by the scenario."""
import json

import pytest

from plant_server.config.scenario import load_scenario
from plant_server.launch import run_scenario
from plant_server.serving.pacing import Pacer
from tests.kit import ROOT

DT = 0.001


class FakeClock:
    """Time moves when the code under test sleeps (by `oversleep` more than asked), when a
    step works (`work`), and by `tick` at every read (a spin loop must end)."""

    def __init__(self, oversleep=0.0, tick=1e-7):
        self.t, self.oversleep, self.tick = 100.0, oversleep, tick
        self.sleeps = []

    def __call__(self):
        self.t += self.tick
        return self.t

    def sleep(self, s):
        assert s > 0
        self.sleeps.append(s)
        self.t += s + self.oversleep

    def work(self, s):
        self.t += s


def paced(clock, works, factor=1.0, spin=0.0005):
    pacer = Pacer(DT, factor, clock, clock.sleep, spin=spin)
    starts = []
    for k, w in enumerate(works):
        pacer.wait(k)
        starts.append(clock.t)
        clock.work(w)
    return pacer, starts


def test_steps_start_on_the_absolute_schedule_without_drift():
    clock = FakeClock(oversleep=0.0003)  # a sleep wakes 0.3 ms late: the 0.5 ms spin covers it
    works = [0.0001 + 0.0007 * ((k * 37) % 10) / 10 for k in range(5000)]  # 0.1-0.8 ms of work
    pacer, starts = paced(clock, works)
    t0 = starts[0]
    assert max(abs(s - (t0 + k * DT)) for k, s in enumerate(starts)) < 1e-5  # every step in its slot
    assert starts[-1] - t0 == pytest.approx(4999 * DT, abs=1e-5)  # 5 s simulated took 5 s: no drift
    assert pacer.overruns == 0 and max(pacer.lateness) < 1e-5
    # Slept when more than the spin was left (works under 0.5 ms), then spun the rest
    assert len(clock.sleeps) == sum(DT - w > 0.0005 for w in works[:-1]) == 2999
    assert all(s < DT - 0.0005 for s in clock.sleeps)


def test_a_factor_shortens_the_period():
    clock = FakeClock()
    pacer, starts = paced(clock, [0.0001] * 100, factor=4.0)
    assert pacer.period == DT / 4
    assert starts[-1] - starts[0] == pytest.approx(99 * DT / 4, abs=1e-5)


def test_a_late_step_is_an_overrun_and_the_next_ones_catch_up():
    works = [0.0002] * 30
    works[10] = 0.0035  # step 10 works 3.5 periods: steps 11-13 lose their slots
    clock = FakeClock()
    pacer, starts = paced(clock, works)
    t0 = starts[0]
    late = [s - (t0 + k * DT) for k, s in enumerate(starts)]
    assert late[11] == pytest.approx(0.0025, abs=1e-5)  # step 10 ended 3.5 ms after its slot began
    assert late[12] < late[11] and late[13] < late[12]  # back to back: catching up, not drifting
    assert all(abs(x) < 1e-5 for x in late[15:])  # on the old schedule again
    assert pacer.overruns == 2 and pacer.first_overrun[0] == 11  # 11 (2.5 ms) and 12 (1.7 ms) lost theirs
    assert not pacer.overran(late[13]) and late[13] > 0


def test_the_report_gives_the_factor_lateness_percentiles_and_overruns():
    clock = FakeClock()
    works = [0.0002] * 200
    works[50] = 0.0025
    pacer, _ = paced(clock, works)
    r = pacer.report()
    assert set(r) == {"factor", "lateness_us", "overruns"} and r["factor"] == 1.0 and r["overruns"] == 1
    assert r["lateness_us"]["p50"] < 1.0 and r["lateness_us"]["max"] == pytest.approx(1500.0, abs=5.0)  # step 51
    assert r["lateness_us"]["p50"] <= r["lateness_us"]["p99"] <= r["lateness_us"]["max"]


def test_a_factor_must_be_positive():
    with pytest.raises(ValueError, match="must be > 0"):
        Pacer(DT, 0.0, FakeClock(), FakeClock().sleep)


def paced_run(tmp_path, *sets):
    sc = load_scenario(ROOT / "scenarios" / "quickstart.toml", ["run.duration=0.4", *sets])
    return run_scenario(sc, out_dir=tmp_path / "run", transport="inline", plots=False)


@pytest.mark.processes
def test_a_paced_run_takes_its_simulated_time_and_reports_its_lateness(tmp_path):
    res = paced_run(tmp_path, "run.realtime=1")
    assert res.ok, res.error
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["wall_s"] >= 0.399  # 400 steps of 1 ms: the last starts at 399 ms at the earliest
    rt = s["realtime"]
    assert rt["factor"] == 1.0 and set(rt["lateness_us"]) == {"p50", "p99", "max"} and rt["overruns"] >= 0
    unpaced = paced_run(tmp_path / "free")
    assert unpaced.summary["realtime"] is None and unpaced.summary["trace_sha256"] == s["trace_sha256"]


@pytest.mark.processes
def test_overrun_abort_stops_a_run_that_cannot_hold_real_time(tmp_path):
    res = paced_run(tmp_path, "run.realtime=1000", 'run.overrun="abort"')  # a 1 µs period: never held
    assert not res.ok and "real time lost at step" in res.error and "run.overrun" in res.error
    events = (tmp_path / "run" / "events.jsonl").read_text()
    assert '"realtime_overrun"' in events and '"policy": "abort"' in events


@pytest.mark.processes
def test_the_command_line_paces_with_realtime_and_says_so(tmp_path, capsys):
    from plant_server.cli import main
    rc = main(["run", str(ROOT / "scenarios" / "quickstart.toml"), "--realtime", "4", "--transport", "inline",
               "--set", "run.duration=0.2", "--out", str(tmp_path / "cli"), "--no-plots"])
    assert rc == 0
    s = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert s["realtime"]["factor"] == 4.0 and s["wall_s"] >= 0.0499  # 200 steps at a quarter of a ms
    assert "real time x4: steps started late by p50" in capsys.readouterr().out
