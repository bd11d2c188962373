"""Item 11: a scenario names a controller class; only classes with the controller contract
(controller_client.controller.Controller: reset(welcome), __call__(k, y)) are accepted, so
`os:system` and friends are refused before anything is called."""
import subprocess
import sys

import pytest

from tests.kit import ROOT

pytestmark = pytest.mark.processes

CI = ROOT / "scenarios" / "ci"


@pytest.mark.parametrize("spec", ["os:system", "subprocess:Popen", "builtins:print"])
def test_run_refuses_a_callable_that_is_not_a_controller_and_runs_nothing(tmp_path, spec):
    mark = tmp_path / "ran"
    r = subprocess.run([sys.executable, "-m", "plant_server", "run", str(CI / "passive.toml"), "--out",
                        str(tmp_path / "out"), "--no-plots", "--quiet", "--transport", "memory",
                        "--set", f'controller.name="{spec}"',
                        "--set", f'controller.params.command="touch {mark}"',
                        "--set", f'controller.params.args="touch {mark}"'],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert not mark.exists()
    assert "controller.name" in r.stderr and "not a controller class" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_controller_client_refuses_os_system(tmp_path):
    mark = tmp_path / "ran"
    r = subprocess.run([sys.executable, "-m", "controller_client", "os:system", "--endpoint", "tcp://127.0.0.1:9",
                        "--set", f'command="touch {mark}"', "--connect-timeout", "1"],
                       capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode != 0
    assert not mark.exists()
    assert "not a controller class" in r.stderr, r.stderr


def test_fmu_and_registered_and_user_classes_still_load():
    from controller_client.controllers import make_controller
    assert type(make_controller("pd", {"kp": 1.0})).__name__ == "PD"
    assert type(make_controller(f"{ROOT / 'examples' / 'my_controller.py'}:Skyhook")).__name__ == "Skyhook"
