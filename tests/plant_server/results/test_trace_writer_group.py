"""The trace-writer process is the run's, not the terminal's: it runs in its own process group, so
a Ctrl-C at the terminal (SIGINT to the foreground group) reaches the run, which ends the writer
by closing its pipe. Before, a writer still importing when Ctrl-C came printed a KeyboardInterrupt
traceback into a stopped study's output."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.plant_server.run_kit import children_of
from plant_server.results.recorder import Recorder

pytestmark = pytest.mark.processes


def _writers() -> list[int]:
    return [p for p in children_of(os.getpid())
            if b"plant_server.results.trace_writer" in Path(f"/proc/{p}/cmdline").read_bytes()]


def test_the_trace_writer_is_not_in_the_terminals_process_group(tmp_path):
    before = set(_writers())
    rec = Recorder(tmp_path, measurements=[("x", "m")], controls=[("f", "N", -1.0, 1.0)], dt=0.001,
                   recording=False)
    try:
        [writer] = [p for p in _writers() if p not in before]
        assert os.getpgid(writer) == writer != os.getpgid(0)
        rec.step(0, (1.0,), (0.0,))
    finally:
        rec.close()
    assert (tmp_path / "trace.csv").read_text().count("\n") == 2  # header and the row: it wrote, then ended
    assert writer not in _writers()
