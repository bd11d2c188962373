"""`plant-server report` streams the trace (issue 24, finding 11): what it holds grows with the
columns' arrays (8 bytes a value), not with the file's text. It needed ~1-2 KB per step before,
so 10^7 steps were killed for memory after the run.

Measured as the slope of the report process's peak memory between two traces of the same shape
(a small and a large one) in one test run, so what the interpreter and numpy take at start does
not count and no figure from another machine is assumed."""
from __future__ import annotations

import pytest

from tests.plant_server.results.memory_kit import VALUES, report_peak_kb, write_trace

pytestmark = pytest.mark.processes


def test_report_memory_grows_with_the_arrays_not_the_text(tmp_path):
    small, large = 40_000, 200_000
    a = report_peak_kb(write_trace(tmp_path / "small", small))
    b = report_peak_kb(write_trace(tmp_path / "large", large))
    assert (a["rows"], b["rows"]) == (small, large)
    per_row = (b["kb"] - a["kb"]) * 1024 / (large - small)
    # The arrays are 96 bytes a row and the analysis makes a few temporaries of one column each;
    # holding the text (as before: ~1 KB a row for this trace, more for wider ones) cannot pass.
    assert per_row < 6 * 8 * VALUES, f"report holds {per_row:.0f} bytes per step"
