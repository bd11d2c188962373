"""Real-time pacing for hardware in the loop: step k starts at t0 + k * dt / factor, on an
absolute schedule (a late step does not push the later ones back: the run catches up, so
10 s simulated at factor 1 take 10 s of wall time). The wait sleeps until shortly before
the slot, then spins on the clock for the rest (a sleep wakes late by tens of µs to ms).

Pure: the clock and the sleep are handed in (the server passes time.perf_counter and
time.sleep; tests/plant_server/serving/test_pacing.py a fake clock).
"""
from __future__ import annotations

from array import array
from typing import Callable

DEFAULT_SPIN = 0.0005  # s of spinning before each slot: covers a sleep's usual lateness


class Pacer:
    """`wait(k)` blocks until step k's slot and returns how late it starts (s). A step that
    starts a whole period or more late has lost its slot: an overrun (`overran(late)`)."""

    def __init__(self, dt: float, factor: float, clock: Callable[[], float], sleep: Callable[[float], None],
                 spin: float = DEFAULT_SPIN):
        if not factor > 0:
            raise ValueError(f"realtime factor {factor!r}: it must be > 0 (1 = wall-clock speed, 2 = twice as fast)")
        self.factor = factor
        self.period = dt / factor
        self.clock, self.sleep, self.spin = clock, sleep, spin
        self.t0: float | None = None
        self.lateness = array("d")
        self.overruns = 0
        self.first_overrun: tuple[int, float] | None = None  # (step, lateness s)

    def start(self) -> None:
        """Step 0's slot is now."""
        self.t0 = self.clock()

    def anchor(self, k: int) -> None:
        """Step k's slot is now at the earliest, the later ones follow on the schedule: the run
        calls this after the first answer, which may include a controller's gain design and has
        the start deadline, so that it does not count against the schedule."""
        now = self.clock()
        self.t0 = now - k * self.period if self.t0 is None else max(self.t0, now - k * self.period)

    def wait(self, k: int) -> float:
        if self.t0 is None:
            self.start()
        clock = self.clock
        target = self.t0 + k * self.period
        now = clock()
        if target - now > self.spin:
            self.sleep(target - now - self.spin)
            now = clock()
        while now < target:  # the last stretch: spin, a sleep would wake too late
            now = clock()
        late = now - target
        self.lateness.append(late)
        if self.overran(late):
            self.overruns += 1
            if self.first_overrun is None:
                self.first_overrun = (k, late)
        return late

    def overran(self, late: float) -> bool:
        return late >= self.period

    def report(self) -> dict:
        """summary.json's `realtime`: the factor, lateness percentiles (µs), overruns."""
        ts = sorted(self.lateness)
        q = (lambda p: round(ts[min(len(ts) - 1, int(p * (len(ts) - 1)))] * 1e6, 1)) if ts else (lambda p: None)
        return {"factor": self.factor, "lateness_us": {"p50": q(0.5), "p99": q(0.99), "max": q(1.0)},
                "overruns": self.overruns}
