"""--pin auto|none|N (plant_server/cpu_pin.py): the choice, the parsing, and real pinning in a
child process (the test process keeps its CPUs)."""
import os
import subprocess
import sys

import pytest

from tests.kit import ROOT
from plant_server.config.errors import ScenarioError
from plant_server.config.scenario import load_scenario
from plant_server.cpu_pin import busy_fractions, parse_pin, pick_cpu
from protocol.errors import ConfigError

pytestmark = pytest.mark.processes


def test_auto_takes_the_least_busy_cpu_and_ties_go_to_the_highest():
    assert pick_cpu({0, 1, 2, 3}, {0: 0.9, 1: 0.95, 2: 0.1, 3: 0.5}) == 2
    assert pick_cpu({0, 1}, {0: 0.2, 1: 0.2}) == 1
    assert pick_cpu({0, 1}, {}) == 1  # nothing known: the old choice, the last CPU
    assert pick_cpu({0}, {0: 1.0, 1: 0.0}) == 0  # never one outside the allowed set


@pytest.mark.parametrize("value,choice", [(True, "auto"), ("auto", "auto"), (False, "none"), ("none", "none"),
                                          (0, 0), ("1", 1)])
def test_pin_values(value, choice):
    assert parse_pin(value) == choice


@pytest.mark.parametrize("value", ["fast", -1, 1.5, "2x"])
def test_a_bad_pin_says_what_is_allowed(value):
    with pytest.raises(ConfigError, match="expected auto, none or a CPU number"):
        parse_pin(value)


def test_the_scenario_key_takes_the_same_values():
    quick = ROOT / "scenarios" / "quickstart.toml"
    assert load_scenario(quick).transport.pin == "auto"
    assert load_scenario(quick, ["transport.pin=false"]).transport.pin == "none"
    assert load_scenario(quick, ["transport.pin=0"]).transport.pin == 0
    with pytest.raises(ScenarioError, match="transport.pin: expected auto, none, true, false or a CPU number"):
        load_scenario(quick, ['transport.pin="sometimes"'])


def test_busy_fractions_cover_every_cpu_of_this_machine():
    busy = busy_fractions(0.05)
    assert set(busy) == set(range(os.cpu_count())) and all(0.0 <= b <= 1.0 for b in busy.values())


def pinned_in_child(choice: str) -> subprocess.CompletedProcess:
    code = ("import os; from plant_server.launch import pin_to_one_cpu; "
            f"cpu = pin_to_one_cpu({choice}); print(cpu, sorted(os.sched_getaffinity(0)))")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)


def test_pinning_for_real_in_a_child_process():
    allowed = sorted(os.sched_getaffinity(0))
    r = pinned_in_child(str(allowed[0]))
    assert r.stdout.split(None, 1) == [str(allowed[0]), f"[{allowed[0]}]\n"], r.stderr
    cpu, mask = pinned_in_child('"auto"').stdout.split(None, 1)
    assert int(cpu) in allowed and mask == f"[{cpu}]\n"
    assert pinned_in_child('"none"').stdout == f"None {allowed}\n"
    r = pinned_in_child("999")
    assert r.returncode != 0 and "CPU 999 is not one this process may use" in r.stderr
