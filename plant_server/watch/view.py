"""What `plant-server watch` shows, computed from the observer's messages: the step, the
time, one signal's mean / std / min over the last second of wall time (the contact force by
default), the active controller, the steps left out. Pure: fed messages and the time `now`.
"""
from __future__ import annotations

import math
from collections import deque

from protocol.messages import Welcome

WINDOW_S = 1.0


class LiveView:
    def __init__(self, welcome: Welcome, signal: str = "contact_force", window_s: float = WINDOW_S):
        names = [m.name for m in welcome.measurements]
        if signal not in names:
            raise KeyError(f"the plant has no measurement {signal!r}; it offers: {', '.join(names)}")
        self.signal, self.unit = signal, welcome.measurements[names.index(signal)].unit
        self.index = names.index(signal)
        self.dt, self.t0, self.n_steps = welcome.dt, welcome.t0, welcome.n_steps
        self.window_s = window_s
        self.k: int | None = None
        self.u: list[float] | None = None
        self.active: str | None = None
        self.dropped = 0
        self.recent: deque[tuple[float, int, float]] = deque()  # (wall, k, value)
        self.ended: str | None = None

    def state(self, k: int, y, now: float) -> None:
        self.k = k
        self.recent.append((now, k, float(y[self.index])))
        self._trim(now)

    def control(self, k: int, u) -> None:
        self.u = list(u)

    def notice(self, dropped: int, active: str | None) -> None:
        self.dropped += dropped
        self.active = active

    def end(self, why: str) -> None:
        self.ended = why

    def _trim(self, now: float) -> None:
        recent = self.recent
        while recent and recent[0][0] < now - self.window_s:
            recent.popleft()

    def stats(self, now: float) -> dict:
        """The view's numbers: step, t, the signal over the window, steps/s received."""
        self._trim(now)
        values = [v for _, _, v in self.recent]
        n = len(values)
        mean = sum(values) / n if n else None
        std = math.sqrt(sum((v - mean) ** 2 for v in values) / n) if n else None
        span = (self.recent[-1][1] - self.recent[0][1]) if n > 1 else 0
        return {"k": self.k, "t": None if self.k is None else self.t0 + self.k * self.dt, "n": n,
                "mean": mean, "std": std, "min": min(values) if n else None, "active": self.active,
                "dropped": self.dropped, "sim_steps_per_s": span / self.window_s}

    def line(self, now: float) -> str:
        s = self.stats(now)
        if s["k"] is None:
            return "waiting for the first step" + (f" ({self.ended})" if self.ended else "")
        num = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
        text = (f"step {s['k']}/{self.n_steps}  t {s['t']:.3f} s  {self.signal} [{self.unit}] last {self.window_s:g} s: "
                f"mean {num(s['mean'])} std {num(s['std'])} min {num(s['min'])}  "
                f"controller {s['active'] or '-'}  {s['sim_steps_per_s']:,.0f} steps/s")
        if s["dropped"]:
            text += f"  ({s['dropped']} steps not shown: the view was slower than the run)"
        if self.ended:
            text += f"  [{self.ended}]"
        return text
