import os
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, settings

from tests import leftovers, process_marker, workers


def pytest_configure(config):
    # No files left behind (tests/leftovers.py); the `processes` marker kept true (tests/process_marker.py);
    # the tests that share a module fixture kept on one xdist worker (tests/workers.py).
    for plugin in (leftovers, process_marker, workers):
        if not config.pluginmanager.is_registered(plugin):
            config.pluginmanager.register(plugin, plugin.__name__)


# The long fuzz run: python -m pytest tests/protocol/test_fuzz.py --hypothesis-profile=fuzz
settings.register_profile("fuzz", max_examples=20_000, deadline=None, suppress_health_check=list(HealthCheck))
# Hypothesis' own clocks are wall-clock limits too (200 ms per example, "input generation is
# slow"): on a loaded 2-core machine they fail tests that are right. The default has none.
settings.register_profile("default", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("default")


@pytest.fixture
def run_cli(tmp_path):
    """Run a console script as a real process; returns the CompletedProcess."""
    def run(*args: str, timeout: float = 120.0, env: dict | None = None) -> subprocess.CompletedProcess:
        e = dict(os.environ, **(env or {}))
        return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                              timeout=timeout, cwd=tmp_path, env=e)
    return run
