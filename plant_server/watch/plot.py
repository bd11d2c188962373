"""`plant-server watch --plot`: a live matplotlib window of the watched signal's last seconds
of simulated time (a line per pantograph of a grouped plant), titled with the view's line. The receiving loop runs on a thread, the
window on the main thread (matplotlib wants it there); closing the window ends the watch,
never the run."""
from __future__ import annotations

import threading
import time
from collections import deque

from protocol import errors as E

from plant_server.watch.observer import watch
from plant_server.watch.view import LiveView

PLOT_SECONDS = 10.0  # simulated seconds in the window
REDRAW_MS = 200


class SignalTrace:
    """The points (k, value) the window shows: the newest of each message, the last
    PLOT_SECONDS of simulated time. `on_message` runs on the receiving thread, `draw` on the
    window's; a deque's appends and pops are atomic, `draw` takes a copy."""

    def __init__(self, seconds: float = PLOT_SECONDS, group: str | None = None):
        self.seconds = seconds
        self.group = group  # a grouped plant: the pantograph whose signal this is
        self.points: deque[tuple[int, float]] = deque()
        self.view: LiveView | None = None

    def on_message(self, view: LiveView, now: float) -> None:
        self.view = view
        series = view.pantographs[self.group] if self.group is not None else view
        if series.recent and (not self.points or self.points[-1][0] != series.recent[-1][1]):
            k, value = series.recent[-1][1], series.recent[-1][2]
            self.points.append((k, value))
            while self.points and (k - self.points[0][0]) * view.dt > self.seconds:
                self.points.popleft()

    def draw(self, ax, line, now: float) -> bool:
        """Put the points into `line` on `ax`; False while there is nothing to show."""
        view, points = self.view, list(self.points)
        if view is None or not points:
            return False
        line.set_data([view.t0 + k * view.dt for k, _ in points], [v for _, v in points])
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{view.signal} [{view.unit}]")
        ax.set_title(view.line(now)[:90], fontsize=8)
        ax.relim()
        ax.autoscale_view()
        return True


class SignalTraces:
    """What the window draws: one SignalTrace (and line) per pantograph of a grouped plant,
    one for a single pantograph; made at the first message, when the plant's channels are known."""

    def __init__(self, seconds: float = PLOT_SECONDS):
        self.seconds = seconds
        self.traces: dict[str | None, SignalTrace] = {}
        self.lines: dict = {}
        self.view: LiveView | None = None

    def on_message(self, view: LiveView, now: float) -> None:
        if not self.traces:
            self.traces = {g: SignalTrace(self.seconds, g) for g in (list(view.pantographs) or [None])}
        self.view = view
        for feed in self.traces.values():
            feed.on_message(view, now)

    def draw(self, ax, now: float) -> bool:
        drawn = False
        for group, feed in list(self.traces.items()):
            if group not in self.lines:
                (self.lines[group],) = ax.plot([], [], label=group)
            drawn = feed.draw(ax, self.lines[group], now) or drawn
        if drawn and len(self.traces) > 1 and ax.get_legend() is None:
            ax.legend(loc="upper left", fontsize=8)
        return drawn


NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def can_show() -> str | None:
    """None if matplotlib can open a window here, else why not."""
    import matplotlib.pyplot as plt
    backend = plt.get_backend().lower()
    if backend in NON_INTERACTIVE:
        return (f"matplotlib's backend here is {backend!r}, which cannot open a window (no display; "
                "set MPLBACKEND, e.g. TkAgg, on a machine with one)")
    return None


def watch_with_plot(endpoint: str, on_message, kw: dict) -> LiveView:
    """watch() on a thread, feeding `on_message` (the printer) and the window until the run
    ends or the window is closed ("window closed")."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation


    trace, box = SignalTraces(), {}

    def both(view: LiveView, now: float) -> None:
        on_message(view, now)
        trace.on_message(view, now)

    def receive():
        try:
            box["result"] = watch(endpoint, on_message=both, **kw)
        except BaseException as e:  # shown by the command, after the window closes
            box["error"] = e

    t = threading.Thread(target=receive, name="pantocosim-watch", daemon=True)
    t.start()
    fig, ax = plt.subplots()

    def redraw(_frame):
        trace.draw(ax, time.monotonic())
        return tuple(trace.lines.values())

    animation = FuncAnimation(fig, redraw, interval=REDRAW_MS, cache_frame_data=False)  # held: else it stops
    plt.show()  # until the window is closed
    del animation
    if t.is_alive():  # closed before the run ended: the receiving thread ends with the process
        if trace.view is None:
            raise E.ConnectError("the window was closed before the plant sent anything")
        trace.view.end("window closed")
        return trace.view
    if "error" in box:
        raise box["error"]
    return box["result"]
