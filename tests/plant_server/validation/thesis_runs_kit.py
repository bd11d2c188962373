"""The thesis validation's steady runs, each made once per test process.

`plant-server validate` (calibration/test_calibrate.py's doc test) makes 162 steady runs; the
spectrum tests here ask for a dozen of the same ones (the same scenario_case, the same
steady_stats, the same process: the same numbers), five of them on the FE catenary. They
share them through this memo, keyed by the run's whole case: the tests that use it carry
GROUP (an xdist group: one worker), and whichever runs first makes the runs, the others read
them (`-n 0` or a single file: each makes what it needs)."""
from __future__ import annotations

import copy

import pytest

from plant_server.calibration.steady import steady_stats

GROUP = pytest.mark.xdist_group("thesis-runs")
_RUNS: dict[str, dict] = {}


def case_key(case: dict) -> str:
    """A case's identity: every keyword of the run (scenario_case's dict plus `bands`)."""
    return repr(sorted(case.items()))


def steady(case: dict) -> dict:
    """steady_stats(case), made once per process (a copy: a test may change what it gets)."""
    key = case_key(case)
    if key not in _RUNS:
        _RUNS[key] = steady_stats(case)
    return copy.deepcopy(_RUNS[key])


def remembering(simulate_many):
    """simulate_many (calibration/steady.py) that makes only the runs not made yet in this
    process and remembers the ones it made: for thesis.build's `simulate_many`."""
    def run(cases, pool, fn=steady_stats):
        if fn is not steady_stats:
            return simulate_many(cases, pool, fn)
        todo = list({case_key(c): c for c in cases if case_key(c) not in _RUNS}.values())
        for case, stats in zip(todo, simulate_many(todo, pool, fn)):
            _RUNS[case_key(case)] = stats
        return [copy.deepcopy(_RUNS[case_key(c)]) for c in cases]
    return run
