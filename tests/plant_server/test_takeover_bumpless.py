"""Issue 23 item 8: pd takes over a running plant bumpless. Its running mean of the head (1 s)
starts from ACTIVATE's history (by default the last 2 s of rows), where it would be had pd run
all along, instead of at the head's position at the swap: taking over when the head is far
from its mean used to push the contact force's mean up by ~20 N for a second and decay over
six spans. The plant is deterministic, so a passive run of the same scenario is the truth the
takeover run is held to, step for step, until the swap and after it.

The bounds: PD's control has no mean of its own once its reference is the head's mean, so the
contact force's mean after the takeover stays the passive one, within a fifth of the passive
force's standard deviation (25 N here: 5 N), and pd's mean control over the first second within
twice that of 0 (pd started at step 0 averages up to 5.3 N over a second; the old start gave
22 N at the worst moment); in the first 50 ms after the swap the force
departs from the passive force by less than the passive force itself moves in 50 ms (the
median over the run, 6.8 N here): no jump."""
import csv
import json
import subprocess

import numpy as np
import pytest

from tests.kit import wait_for_rows
from tests.plant_server.run_kit import controller, py, serve

pytestmark = pytest.mark.processes

SCENARIO = """
[run]
duration = {duration}
dt = 0.001
[plant]
model = "en50318-2mass"
catenary = "analytic"
speed = 250.0
actuator = "frame"
[plant.catenary_params]
k0 = 2000.0
alpha = 0.3
span = 65.0
[controller]
name = "passive"
[analysis]
skip_spans = 1
"""
TAKEOVER = """
[[standby]]
controller = "pd"
[[swap]]
step = {step}
to = "pd"
"""


def _trace(out) -> dict[str, np.ndarray]:
    with open(out / "trace.csv") as f:
        rows = list(csv.DictReader(f))
    return {key.split(" [")[0]: np.array([float(r[key]) for r in rows])
            for key in rows[0] if key not in ("controller",)}


def _run(tmp_path, name: str, text: str) -> dict[str, np.ndarray]:
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    r = subprocess.run(py("plant_server", "run", str(f), "--quiet", "--no-plots", "--transport", "inline",
                          "--out", str(tmp_path / name)), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return _trace(tmp_path / name)


def _assert_bumpless(passive: dict, taken: dict, k: int) -> None:
    f_p, f_t, u = passive["contact_force"], taken["contact_force"], taken["control_force"]
    assert np.array_equal(f_p[:k], f_t[:k])  # the same run until the swap
    bound = 0.2 * np.std(f_p)                # 5 N here
    jump = np.max(np.abs(f_t[k:k + 51] - f_p[k:k + 51]))  # the first 50 ms
    own = np.median([np.ptp(f_p[j:j + 51]) for j in range(1000, len(f_p) - 51, 10)])  # ~6.8 N here
    assert jump < own, (k, jump, own)
    first = slice(k, k + 1000)               # the first second after the swap
    assert abs(f_t[first].mean() - f_p[first].mean()) < bound, (k, f_t[first].mean(), f_p[first].mean())
    # pd's control has no mean of its own: started at step 0, it averages up to 5.3 N over a second
    assert abs(u[first].mean()) < 2 * bound, (k, u[first].mean())
    rest = slice(k + 1000, min(len(f_t), k + 3000))
    assert abs(f_t[rest].mean() - f_p[rest].mean()) < bound, (k, f_t[rest].mean(), f_p[rest].mean())


def test_pd_takes_over_bumpless_at_the_worst_moment(tmp_path):
    """A scheduled swap (the same ACTIVATE as --takeover) when the head is furthest from its
    mean: where a reference started at the head's position is most wrong (~27 mm: 2000 N/m
    of kp make it ~54 N)."""
    passive = _run(tmp_path, "passive", SCENARIO.format(duration=8.0))
    z = passive["z_head"]
    k = max(range(3000, 4500), key=lambda j: abs(z[j] - z[j - 2000:j].mean()))
    assert abs(z[k] - z[k - 2000:k].mean()) > 0.02  # the test means something: a bad moment
    taken = _run(tmp_path, "taken", SCENARIO.format(duration=8.0) + TAKEOVER.format(step=k))
    _assert_bumpless(passive, taken, k)


def test_a_live_takeover_process_is_bumpless(tmp_path):
    """The real thing: serve (paced in real time so that a controller can come during the run), a
    passive controller process, then `controller-client pd --takeover` at whatever step it arrives."""
    text = SCENARIO.format(duration=10.0)
    passive = _run(tmp_path, "passive", text)
    f = tmp_path / "live.toml"
    f.write_text(text)
    out = tmp_path / "live"
    plant, ep = serve(out, "--set", "run.realtime=1", scenario=f)
    procs = [controller("passive", ep)]
    try:
        wait_for_rows(out / "trace.csv", 3000, timeout=60)  # the history then holds no start transient
        procs.append(controller("pd", ep, "--takeover"))
        assert plant.wait(timeout=120) == 0, plant.stderr.read()
        for p in procs:
            assert p.wait(timeout=30) == 0, p.stderr.read()
    finally:
        for p in [plant, *procs]:
            if p.poll() is None:
                p.kill()
                p.wait()
    timeline = json.loads((out / "summary.json").read_text())["controllers"]
    assert [c["name"] for c in timeline] == ["passive", "pd"], timeline
    k = timeline[1]["from_step"]
    assert k <= 8000, f"pd took over at step {k}: too late to judge a second of it"
    _assert_bumpless(passive, _trace(out), k)
