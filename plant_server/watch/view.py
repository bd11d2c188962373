"""What `plant-server watch` shows, computed from the observer's messages: the step, the
time, one signal's mean / std / min over the last second of wall time (the contact force by
default), the active controller, the steps left out. Pure: fed messages and the time `now`.

A grouped plant (several pantographs, channels `GROUP.NAME`: plants/groups.py) has no
`contact_force` but `lead.contact_force`, `trail.contact_force`: the view then holds a view
per pantograph (`pantographs`, in the plant's order), each on its own `G.<signal>`, and its
line shows each pantograph's numbers under its name. `--signal lead.z_head` watches one.
"""
from __future__ import annotations

import math
from collections import deque

from protocol.messages import Welcome

from plant_server.analysis.pantographs import group_controller

WINDOW_S = 1.0


def _pantograph_signals(names: list[str], signal: str) -> dict[str, str]:
    """group -> `group.signal` for every measurement of that form (plant order)."""
    out = {}
    for name in names:
        group, sep, rest = name.partition(".")
        if sep and group and rest == signal:
            out.setdefault(group, name)
    return out


class LiveView:
    def __init__(self, welcome: Welcome, signal: str = "contact_force", window_s: float = WINDOW_S):
        names = [m.name for m in welcome.measurements]
        grouped = {} if signal in names else _pantograph_signals(names, signal)
        if signal not in names and not grouped:
            raise KeyError(f"the plant has no measurement {signal!r}; it offers: {', '.join(names)}")
        # a grouped plant: one view per pantograph, each on its own measurement
        self.pantographs = {g: LiveView(welcome, full, window_s) for g, full in grouped.items()}
        first = names.index(next(iter(grouped.values()))) if grouped else names.index(signal)
        self.signal, self.unit = signal, welcome.measurements[first].unit
        self.index = first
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
        for view in self.pantographs.values():
            view.state(k, y, now)

    def control(self, k: int, u) -> None:
        self.u = list(u)

    def notice(self, dropped: int, active: str | None) -> None:
        self.dropped += dropped
        self.active = active
        for group, view in self.pantographs.items():
            view.active = None if active is None else group_controller(active, group) or None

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
        out = {"k": self.k, "t": None if self.k is None else self.t0 + self.k * self.dt, "n": n,
               "mean": mean, "std": std, "min": min(values) if n else None, "active": self.active,
               "dropped": self.dropped, "sim_steps_per_s": span / self.window_s}
        if self.pantographs:  # the run's numbers are each pantograph's: none of the run as a whole
            out.update(mean=None, std=None, min=None, pantographs={
                g: {key: v.stats(now)[key] for key in ("n", "mean", "std", "min", "active")}
                for g, v in self.pantographs.items()})
        return out

    def line(self, now: float) -> str:
        s = self.stats(now)
        if s["k"] is None:
            return "waiting for the first step" + (f" ({self.ended})" if self.ended else "")
        num = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
        head = f"step {s['k']}/{self.n_steps}  t {s['t']:.3f} s  {self.signal} [{self.unit}] last {self.window_s:g} s: "
        if self.pantographs:
            text = head + "  ".join(
                f"{g} mean {num(p['mean'])} std {num(p['std'])} min {num(p['min'])} ({p['active'] or '-'})"
                for g, p in s["pantographs"].items()) + f"  {s['sim_steps_per_s']:,.0f} steps/s"
        else:
            text = (head + f"mean {num(s['mean'])} std {num(s['std'])} min {num(s['min'])}  "
                    f"controller {s['active'] or '-'}  {s['sim_steps_per_s']:,.0f} steps/s")
        if s["dropped"]:
            text += f"  ({s['dropped']} steps not shown: the view was slower than the run)"
        if self.ended:
            text += f"  [{self.ended}]"
        return text

