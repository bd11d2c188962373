"""What `plant-server run` hands the controller processes it starts, as real processes over TCP:
the scenario's [controller.params] arrive exactly (strings with newlines and quotes, tables with
quoted keys, floats to the last bit), and under --realtime the first answer (which may include
a gain design) does not count against the schedule."""
import json
import subprocess
import sys

import pytest

from tests.kit import ROOT

pytestmark = pytest.mark.processes

PARAMS = {
    "note": 'two\nlines, a "quote" and a \\ backslash',
    "table": {"a.b": 1, "x y": [1.5, "z"], "nested": {"deep key": "v"}},
    "tiny": 5e-324, "third": 0.1 + 0.2, "big": 2 ** 62, "flag": True, "empty": "",
}

ECHO = '''
import json

class Echo:
    """Writes the parameters it was built with (as JSON) to `out`; then a passive controller."""
    def __init__(self, out, first_sleep=0.0, **params):
        self.out, self.first_sleep, self.params = out, first_sleep, params

    def reset(self, welcome):
        with open(self.out, "w") as f:
            json.dump(self.params, f)
        self.n_u = len(welcome.controls)

    def __call__(self, k, y):
        if k == 0 and self.first_sleep:
            import time
            time.sleep(self.first_sleep)  # a gain design on the first answer
        return [0.0] * self.n_u
'''


def toml(v) -> str:
    """TOML text for the test's values (json's strings are TOML basic strings)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {toml(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(toml(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return json.dumps(v)


def scenario(tmp_path, params: dict, run_extra: str = "") -> str:
    (tmp_path / "echo.py").write_text(ECHO)
    base = (ROOT / "scenarios" / "ci" / "passive.toml").read_text().split("\n[expect]")[0]
    base = base.replace('[controller]\nname = "passive"', f'[controller]\nname = "{tmp_path / "echo.py"}:Echo"')
    base = base.replace("[run]\n", "[run]\n" + run_extra)
    lines = [base, "[controller.params]"] + [f"{json.dumps(k)} = {toml(v)}" for k, v in params.items()]
    path = tmp_path / "echo.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def run(*args, timeout=180):
    return subprocess.run([sys.executable, "-m", "plant_server", "run", *args, "--no-plots", "--quiet"],
                          capture_output=True, text=True, timeout=timeout)


def test_a_scenarios_params_reach_the_spawned_controller_exactly(tmp_path):
    got = tmp_path / "got.json"
    params = dict(PARAMS, out=str(got))
    r = run(scenario(tmp_path, params), "--out", str(tmp_path / "run"), "--set", "run.duration=0.05")
    assert r.returncode == 0, r.stderr
    received = json.loads(got.read_text())
    assert received == PARAMS  # every value and type, keys with dots and spaces too (not `out`: Echo keeps it)
    assert received["tiny"] == 5e-324 and received["third"] == 0.1 + 0.2


def test_realtime_abort_does_not_count_the_first_answer_against_the_schedule(tmp_path):
    # the first answer takes 0.5 s, 25 periods of the slowed schedule (20 ms per step); every
    # later one is immediate, so no later step can be a period late
    got = tmp_path / "got.json"
    sc = scenario(tmp_path, {"out": str(got), "first_sleep": 0.5}, run_extra='overrun = "abort"\n')
    r = run(sc, "--out", str(tmp_path / "run"), "--set", "run.duration=0.04", "--realtime", "0.05")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["complete"] and s["steps"] == 40 and s["realtime"]["overruns"] == 0
