"""plant-server watch: the live view's numbers (pure), and the command on a live run, all
real processes (serve, a controller, watch piped: one line per second)."""
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.kit import ROOT, spawn_controller
from plant_server.watch.view import LiveView
from protocol.messages import ControlSignal, Signal, Welcome

pytestmark = pytest.mark.processes

WELCOME = Welcome("s", 0.001, 0.5, 100, (Signal("x", "m"), Signal("contact_force", "N")),
                  (ControlSignal("f", "N", -1.0, 1.0),), {}, "", False)


def test_the_view_summarizes_the_last_second_of_the_signal():
    v = LiveView(WELCOME)
    for k, (now, fc) in enumerate([(0.0, 500.0), (1.5, 100.0), (1.8, 120.0), (2.2, 80.0)]):
        v.state(k, [0.0, fc], now)
    v.notice(7, "pd")
    s = v.stats(2.2)  # the window is (1.2, 2.2]: 100, 120, 80
    assert s["n"] == 3 and s["mean"] == pytest.approx(100.0) and s["min"] == 80.0
    assert s["std"] == pytest.approx((800 / 3) ** 0.5) and s["k"] == 3 and s["t"] == pytest.approx(0.503)
    assert s["active"] == "pd" and s["dropped"] == 7
    line = v.line(2.2)
    assert line.startswith("step 3/100  t 0.503 s  contact_force [N] last 1 s: mean 100.0 std 16.3 min 80.0")
    assert "controller pd" in line and "7 steps not shown" in line


def test_the_view_says_what_the_plant_offers_for_an_unknown_signal():
    with pytest.raises(KeyError, match="no measurement 'z'; it offers: x, contact_force"):
        LiveView(WELCOME, signal="z")


GROUPED = Welcome("s", 0.001, 0.5, 100, (Signal("lead.x", "m"), Signal("lead.contact_force", "N"),
                                        Signal("trail.x", "m"), Signal("trail.contact_force", "N")),
                  (ControlSignal("lead.force", "N", -1.0, 1.0), ControlSignal("trail.force", "N", -1.0, 1.0)),
                  {}, "", False)


def test_a_grouped_plant_has_a_view_per_pantograph():
    """Two pantographs: each its own numbers over the last second, under its name, with its own
    controller cut from the run's `lead=...;trail=...`."""
    v = LiveView(GROUPED)
    assert list(v.pantographs) == ["lead", "trail"]
    samples = [(0.0, 500.0, 1.0), (1.5, 100.0, 0.0), (1.8, 120.0, 30.0), (2.2, 80.0, 60.0)]
    for k, (now, lead, trail) in enumerate(samples):
        v.state(k, [0.0, lead, 0.0, trail], now)
    v.notice(2, "lead=pd;trail=passive")
    s = v.stats(2.2)  # the window is (1.2, 2.2]
    lead, trail = s["pantographs"]["lead"], s["pantographs"]["trail"]
    assert lead["mean"] == pytest.approx(100.0) and lead["min"] == 80.0 and lead["active"] == "pd"
    assert trail["mean"] == pytest.approx(30.0) and trail["min"] == 0.0 and trail["active"] == "passive"
    assert trail["std"] == pytest.approx(np.std([0.0, 30.0, 60.0]))
    assert s["mean"] is None and s["k"] == 3 and s["dropped"] == 2  # no number of "the" pantograph
    line = v.line(2.2)
    assert line.startswith("step 3/100  t 0.503 s  contact_force [N] last 1 s: lead mean 100.0 std 16.3 min 80.0 "
                           "(pd)  trail mean 30.0 std 24.5 min 0.0 (passive)")
    assert "2 steps not shown" in line
    one = LiveView(GROUPED, signal="trail.contact_force")  # one pantograph's signal by its full name
    assert one.pantographs == {} and one.index == 3


def test_the_window_draws_a_line_per_pantograph():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from plant_server.watch.plot import SignalTraces
    v, feed = LiveView(GROUPED), SignalTraces(seconds=1.0)
    for k in range(20):
        v.state(k, [0.0, 100.0 + k, 0.0, 50.0 - k], k * 0.01)
        feed.on_message(v, k * 0.01)
    fig, ax = plt.subplots()
    assert feed.draw(ax, now=0.2)
    assert [ln.get_label() for ln in ax.get_lines()] == ["lead", "trail"]
    assert list(feed.lines["lead"].get_ydata()) == [100.0 + k for k in range(20)]
    assert list(feed.lines["trail"].get_ydata()) == [50.0 - k for k in range(20)]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["lead", "trail"]
    plt.close(fig)


def test_watch_shows_a_live_run_one_line_per_second_when_piped(tmp_path):
    port_line = []
    serve = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(ROOT / "scenarios" / "pd.toml"),
                              "--endpoint", "tcp://127.0.0.1:0", "--out", str(tmp_path / "run"), "--no-plots",
                              "--quiet", "--set", "run.duration=3.0", "--realtime", "1"],
                             stderr=subprocess.PIPE, text=True, cwd=ROOT)
    watch = ctl = None
    try:
        port_line.append(serve.stderr.readline())
        endpoint = port_line[0].split("listening on ")[1].split()[0]
        watch = subprocess.Popen([sys.executable, "-m", "plant_server", "watch", endpoint],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        # the controller starts the run; the observer may be admitted a little after step 0
        ctl = spawn_controller("pd", endpoint, "--name", "pd")
        out, err = watch.communicate(timeout=120)
        assert watch.returncode == 0, err
        assert serve.wait(60) == 0 and ctl.wait(60) == 0
    finally:
        for p in (serve, watch, ctl):
            if p is not None and p.poll() is None:
                p.kill()
    lines = out.splitlines()
    steps = [ln for ln in lines if ln.startswith("step ")]
    assert len(steps) >= 2 and "contact_force [N] last 1 s: mean" in steps[0] and "controller pd" in steps[0]
    assert steps[-1].startswith("step 2999/3000") and steps[-1].endswith("[finished]")
    assert "\r" not in out  # piped: whole lines, no refresh in place


def _serve(tmp_path, duration: float):
    """A served pd run paced to the wall clock (so that it is still running when watched)."""
    serve = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", str(ROOT / "scenarios" / "pd.toml"),
                              "--endpoint", "tcp://127.0.0.1:0", "--out", str(tmp_path / "run"), "--no-plots",
                              "--quiet", "--set", f"run.duration={duration}", "--realtime", "1"],
                             stderr=subprocess.PIPE, text=True, cwd=ROOT)
    endpoint = serve.stderr.readline().split("listening on ")[1].split()[0]
    return serve, endpoint


def test_the_plot_shows_the_last_seconds_of_the_watched_signal_as_the_trace_has_them(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from plant_server.results.trace import read_trace
    from plant_server.watch.observer import watch
    from plant_server.watch.plot import SignalTrace
    serve, endpoint = _serve(tmp_path, 2.0)
    ctl = None
    try:
        feed = SignalTrace(seconds=1.0)
        ctl = spawn_controller("pd", endpoint, "--name", "pd")
        view = watch(endpoint, on_message=feed.on_message, timeout=60)
        assert serve.wait(60) == 0 and ctl.wait(60) == 0
    finally:
        for p in (serve, ctl):
            if p is not None and p.poll() is None:
                p.kill()
    assert view.ended == "finished"
    fig, ax = plt.subplots()
    (line,) = ax.plot([], [])
    assert feed.draw(ax, line, now=0.0)
    t, values = line.get_xdata(), line.get_ydata()
    trace = read_trace(tmp_path / "run" / "trace.csv")
    force = dict(zip(trace.k.astype(int), trace["contact_force"]))
    dt = view.dt
    # the window: the last second of simulated time, up to the run's last step, each point the trace's
    assert t[-1] == pytest.approx(view.t0 + 1999 * dt) and t[-1] - t[0] <= 1.0 + 1e-9
    assert t[-1] - t[0] > 0.5  # a live view at real time keeps up: most of the second is there
    ks = [round((x - view.t0) / dt) for x in t]
    assert list(values) == [force[k] for k in ks]
    assert ax.get_ylabel() == "contact_force [N]" and ax.get_title().startswith("step 1999/2000")
    plt.close(fig)


def _await_observer(run_dir, timeout: float = 60.0) -> None:
    """Until the plant has admitted an observer (its `connected` event): a watch that imports
    matplotlib first could otherwise connect after a short run has ended."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        path = run_dir / "events.jsonl"
        if path.exists() and any(json.loads(line).get("role") == "observer"
                                 for line in path.read_text().splitlines() if line.strip()):
            return
        time.sleep(0.05)
    raise AssertionError(f"no observer connected within {timeout:g} s")


def test_watch_plot_without_a_display_says_so_and_shows_the_text_view(tmp_path):
    serve, endpoint = _serve(tmp_path, 1.0)
    ctl = watch = None
    try:
        env = {**os.environ, "MPLBACKEND": "Agg"}
        watch = subprocess.Popen([sys.executable, "-m", "plant_server", "watch", endpoint, "--plot"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
        _await_observer(tmp_path / "run")  # the run starts with the controller: the watch sees all of it
        ctl = spawn_controller("pd", endpoint, "--name", "pd")
        out, err = watch.communicate(timeout=120)
        assert serve.wait(60) == 0 and ctl.wait(60) == 0
    finally:
        for p in (serve, watch, ctl):
            if p is not None and p.poll() is None:
                p.kill()
    assert watch.returncode == 0, err
    assert "no --plot window: matplotlib's backend here is 'agg'" in err
    assert out.splitlines()[-1].startswith("step 999/1000") and out.splitlines()[-1].endswith("[finished]")
