"""Issue 23 item 5: the rough errors of a first contact, each through the real command line. A bad
controller parameter or name is refused before anything starts (exit 2), blaming only what is
wrong with the nearest right name; a controller's wrong answer says what it returned and what is
needed; a cause is said once; output into a closed pipe ends quietly."""
import os
import subprocess
from pathlib import Path

import pytest

from tests.kit import ROOT
from tests.plant_server.run_kit import CI, py

pytestmark = pytest.mark.processes

HERE = Path(__file__).parent
PD = ROOT / "scenarios" / "pd.toml"


def _run(scenario, tmp_path, *sets, transport="memory"):
    return subprocess.run(py("plant_server", "run", str(scenario), "--quiet", "--no-plots", "--transport", transport,
                             "--out", str(tmp_path / "out"), "--set", "run.duration=0.2", *sets),
                          capture_output=True, text=True, timeout=120)


def test_a_controller_client_parameter_of_the_wrong_type_is_a_usage_error():
    r = subprocess.run(py("controller_client", "pd", "--set", "kp=abc", "--endpoint", "tcp://127.0.0.1:9"),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert "controller 'pd': parameter 'kp': expected a number, got a string 'abc'" in r.stderr, r.stderr


@pytest.mark.parametrize("sets, needle, not_blamed", [
    (("controller.params.kp=abc",), "controller.params.kp: controller 'pd': parameter 'kp': expected a number, "
                                    "got a string 'abc'", ()),
    (("controller.params.kpp=1",), "controller.params.kpp: controller 'pd': unknown parameter 'kpp' "
                                   "(did you mean 'kp'?); it takes: kp, kd, head, frame, mean_tau",
     ("controller.params.kp:", "controller.params.kd:", "'kd', 'kp'")),
    (("controller.name=lqrr",), "controller.name: unknown controller 'lqrr' (did you mean 'lqr'?)", ()),
    ((f"controller.name={ROOT / 'examples' / 'my_controller.py'}:SkyHook",),
     "has no 'SkyHook' (did you mean 'Skyhook'?)", ()),
    ((f"controller.name={HERE / 'promise_controllers.py'}:Push", "controller.params.force=true"),
     "controller.params.force: controller", ()),
])
def test_a_bad_controller_is_refused_before_the_run_naming_only_what_is_wrong(tmp_path, sets, needle, not_blamed):
    scenario = CI / "passive.toml" if "Push" in sets[0] else PD
    r = _run(scenario, tmp_path, *[a for s in sets for a in ("--set", s)])
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and needle in r.stderr, r.stderr
    assert "1 problem:" in r.stderr, r.stderr
    for other in not_blamed:
        assert other not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()  # nothing started, nothing written


def test_a_bare_float_answer_says_what_was_returned_and_what_is_needed(tmp_path):
    for transport in ("tcp", "inline"):
        r = _run(CI / "passive.toml", tmp_path, "--set",
                 f"controller.name={HERE / 'promise_controllers.py'}:BareFloat", transport=transport)
        assert r.returncode == 1, r.stderr
        assert "not iterable" not in r.stderr and "Traceback" not in r.stderr, r.stderr
        needle = ("returned a float (0.0) for step 0 where a sequence of 1 control value(s) is needed: "
                  "return a list, e.g. [0.0]")
        assert r.stderr.count(needle) == 1, r.stderr  # said once, and by the controller's name
        assert "promise_controllers.py:BareFloat' returned" in r.stderr, r.stderr


def test_a_controller_that_dies_at_start_is_said_once(tmp_path):
    """A value only the class can refuse (its constructor, in its own process): the run fails,
    and the controller's words appear once, not once per place that noticed."""
    r = _run(CI / "passive.toml", tmp_path, "--set", f"controller.name={HERE / 'promise_controllers.py'}:Refuses",
             "--set", "controller.params.gain=-1", transport="tcp")
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.count("gain must be >= 0, got -1") == 1, r.stderr
    assert "refused its parameters (gain = -1)" in r.stderr, r.stderr


def test_output_into_a_closed_pipe_ends_quietly(tmp_path):
    """`plant-server run … | head -2`: the reader is gone before the summary is printed."""
    read, write = os.pipe()
    os.close(read)  # the reader left before the first line: every write to stdout fails with EPIPE
    try:
        r = subprocess.run(py("plant_server", "run", str(CI / "passive.toml"), "--no-plots", "--transport", "inline",
                              "--out", str(tmp_path / "out"), "--set", "run.duration=0.2"),
                           stdout=write, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert r.returncode == 141, r.stderr  # 128 + SIGPIPE, as cat or seq
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert (tmp_path / "out" / "summary.json").is_file()  # the run itself was not cut short
