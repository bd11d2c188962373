"""The Recorder takes rows from the stepping loop and events from handshake threads at the same
time (issue 14, item 8): with a switch interval of 1 µs every row must still reach trace.csv
whole, in order, exactly once. The real trace-writer process writes the file."""
from __future__ import annotations

import sys
import threading

import pytest

from plant_server.results.recorder import Recorder
from plant_server.results.trace import read_trace

pytestmark = pytest.mark.processes

N = 20000


def test_rows_survive_events_from_other_threads(tmp_path):
    rec = Recorder(tmp_path, measurements=[("x", "m"), ("v", "m/s")], controls=[("f", "N", -1.0, 1.0)],
                   dt=0.001, flush_every=37, recording=False)
    rec.active_controller("c")
    stop = threading.Event()

    def stranger():  # what handshake threads do: events, each one flushes the rows so far
        i = 0
        while not stop.is_set():
            rec.event("rejected", peer=f"stranger {i}", code="auth")
            i += 1

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter can
    threads = [threading.Thread(target=stranger, daemon=True) for _ in range(2)]
    try:
        for t in threads:
            t.start()
        for k in range(N):
            rec.step(k, (k * 1.0, -k * 0.5), (k % 7 - 3.0,))
    finally:
        stop.set()
        for t in threads:
            t.join(10)
        sys.setswitchinterval(old)
    rec.close()
    tr = read_trace(tmp_path / "trace.csv")
    assert not tr.truncated and tr.n_rows == N
    assert list(tr.k) == list(range(N))
    assert list(tr["x"]) == [k * 1.0 for k in range(N)]
    assert list(tr["u_f"]) == [k % 7 - 3.0 for k in range(N)]
