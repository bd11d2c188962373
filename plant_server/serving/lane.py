"""One channel group's share of a run (a pantograph of a grouped plant, or the whole plant):
its own roster (active, standby, shadows), step boundaries (swaps, takeover), Timeline and
ACTIVATE history, and the slices of y and u its controller sees. The serving loop
(server.py) steps every lane of a run in lockstep: the plant advances step k only when every
lane's active controller has answered k.

A plant without groups, or a run with one controller for all channels, has one lane whose
`group` is None and whose slices are the whole vectors (`measurements` None: y goes out as
it is, the hot path of a single pantograph unchanged)."""
from __future__ import annotations

import math
from collections import deque
from typing import Callable

from protocol import errors as E
from protocol.messages import ControlSignal, Signal

from plant_server.serving.boundaries import StepBoundaries
from plant_server.serving.options import ServeOptions, history_rows
from plant_server.serving.roster import Peer, Roster
from plant_server.serving.shadows import Shadows
from plant_server.serving.timeline import Timeline


class GroupRecorder:
    """The run's recorder as one group's parts see it: every event says its group, and a
    shadow's answers are recorded under `GROUP.NAME` (two groups may have shadows of one name),
    as a row of every control of the plant (shadow.csv's columns), NaN where it was not asked."""

    def __init__(self, rec, group: str, ctrl_index: tuple[int, ...], n_controls: int):
        self._rec, self.group = rec, group
        self._index, self._n = ctrl_index, n_controls

    def event(self, kind: str, **fields) -> None:
        self._rec.event(kind, group=self.group, **fields)

    def shadow(self, k: int, name: str, u) -> None:
        row = [math.nan] * self._n
        for j, v in zip(self._index, u):
            row[j] = v
        self._rec.shadow(k, f"{self.group}.{name}", row)


class Lane:
    """One group's controllers and their place in the plant's vectors."""

    def __init__(self, group: str | None, measurements: tuple[Signal, ...], controls: tuple[ControlSignal, ...],
                 model: dict, options: ServeOptions, rec, current_step: Callable[[], int],
                 on_open: Callable[[], None], arrived, *, meas_index: tuple[int, ...] | None = None,
                 ctrl_index: tuple[int, ...] | None = None, n_controls: int = 0):
        self.group = group
        self.measurements, self.controls, self.model = measurements, controls, model
        self.meas_index, self.ctrl_index = meas_index, ctrl_index  # None: every channel, in plant order
        self.rec = rec if group is None else GroupRecorder(rec, group, ctrl_index or (), n_controls)
        self.roster = Roster(arrived)
        self.shadows = Shadows(self.rec, options.step_deadline, options.shadow_lag, current_step)
        self.history: deque = deque(maxlen=history_rows(options.history, options.dt, len(measurements)))
        self.active_name = ""  # who answers from the next row on (the trace's controller column)
        self.timeline = Timeline(self._opened, group=group)
        self._on_open = on_open
        self.boundaries = StepBoundaries(self.roster, self.shadows, self.timeline, options, self.history,
                                         self.drop, self.rec.event, group=group)
        self.wanted = frozenset(n for g, n in _pairs(options.wait_for) if g == group)
        self.warm = None    # the active peer that has answered at least once
        self.t_got = None   # when its last CONTROL came: the plant's own gap to the next STATE is on us

    def _opened(self, name: str) -> None:
        self.active_name = name
        self._on_open()

    def slice(self, y):
        """This lane's measurements out of the plant's y."""
        idx = self.meas_index
        return y if idx is None else [y[i] for i in idx]

    def drop(self, peer: Peer, k: int, error: E.PantocosimError) -> None:
        """A standby or shadow failed (or the active one failed at a swap): record, leave, tell it."""
        fields = self.shadows.take(peer) or {}
        self.rec.event("controller_dropped", name=peer.name, step=k, error=str(error), **fields)
        self.roster.drop(peer)
        peer.channel.give_up(error)  # ERROR only for a protocol error, and then its thread is gone

    def due(self, k: int) -> bool:
        """Something to apply at the boundary before step k (arrivals, a swap due)."""
        b = self.boundaries
        return bool(self.roster.inbox) or bool(b.pending and b.swap_due(k))

    def ready(self) -> bool:
        """An active controller is there, and every controller the run started for this lane."""
        return self.roster.active is not None and self.wanted <= set(self.roster.peers)


def _pairs(wait_for) -> list[tuple[str | None, str]]:
    """ServeOptions.wait_for: names (a run of one lane) or (group, name) pairs."""
    return [w if isinstance(w, tuple) else (None, w) for w in wait_for]
