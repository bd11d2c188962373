"""The pantographs of a grouped run (issue #27: several pantographs on one catenary), seen one
at a time. Pure: functions on a trace (any mapping name -> array).

A grouped plant names its channels `GROUP.NAME` (plants/groups.py): every `G.contact_force`
column is a pantograph G, in the order of the columns (the plant's order, leading first).
:class:`PantographView` shows one pantograph's columns under their single-pantograph names
(`lead.z_head` as `z_head`, `u_lead.force` as `u_force`), with the columns every pantograph
shares (`k`, `t`, an unprefixed `x` or `v`) and the `controller` column cut down to the
pantograph's own controller: so everything written for a single pantograph (analysis,
plots, study metrics) reads a pantograph of a grouped run unchanged.

The trace's one `controller` column holds, in a grouped run with one controller per group,
`lead=lqr-actuator;trail=passive` (groups in plant order); a name without `=` is one
controller answering every group.
"""
from __future__ import annotations

from typing import Iterator, Mapping, Sequence

import numpy as np

__all__ = ["SEPARATOR", "CONTROL_PREFIX", "pantograph_names", "group_controller", "group_controllers",
           "PantographView", "pantograph_model", "has_statistics"]

SEPARATOR = "."           # plants/groups.py's GROUP_SEPARATOR (analysis does not import the plants)
CONTROL_PREFIX = "u_"     # results/format.py: a control's column is u_<control>
MARKER = "contact_force"  # the measurement that makes a group a pantograph


def _names(trace) -> list[str]:
    return [str(n) for n in getattr(trace, "names", trace)]


def pantograph_names(trace) -> list[str]:
    """The groups with a `G.contact_force` column, in column order ([] for a single pantograph)."""
    out = []
    for name in _names(trace):
        group, sep, rest = name.partition(SEPARATOR)
        if sep and group and rest == MARKER and not group.startswith(CONTROL_PREFIX) and group not in out:
            out.append(group)
    return out


def group_controller(value: str, group: str) -> str:
    """The controller of `group` in one value of the controller column: `lead=a;trail=b` ->
    `a` for lead; a value without `=` (one controller for every group) is itself; a group the
    value does not name -> ''."""
    if "=" not in value:
        return value
    for part in value.split(";"):
        g, _, name = part.partition("=")
        if g.strip() == group:
            return name.strip()
    return ""


def group_controllers(column: Sequence[str], group: str) -> np.ndarray:
    """The controller column of a grouped run cut down to `group` (each distinct value parsed once)."""
    column = np.asarray(column)
    if column.size == 0:
        return column
    values, inverse = np.unique(column, return_inverse=True)
    return np.asarray([group_controller(str(v), group) for v in values], dtype=object)[inverse]


class PantographView(Mapping):
    """One pantograph of a grouped trace under single-pantograph column names (read only)."""

    def __init__(self, trace, group: str, groups: Sequence[str]):
        self.group = group
        self.path = getattr(trace, "path", "")
        own, shared = f"{group}{SEPARATOR}", set()
        others = tuple(f"{g}{SEPARATOR}" for g in groups if g != group)
        mapping: dict[str, str] = {}
        units_of = getattr(trace, "units", {}) or {}
        for name in _names(trace):
            if name.startswith(own):
                mapping[name[len(own):]] = name
            elif name.startswith(CONTROL_PREFIX + own):
                mapping[CONTROL_PREFIX + name[len(CONTROL_PREFIX + own):]] = name
            elif name.startswith(others) or name.startswith(tuple(CONTROL_PREFIX + o for o in others)):
                continue
            elif not name.startswith(CONTROL_PREFIX):
                shared.add(name)  # k, t, a shared x or v, the controller column
        for name in shared:
            mapping.setdefault(name, name)  # a pantograph's own column wins over a shared one
        self._trace, self._map = trace, mapping
        self.names = tuple(n for n in self._ordered(trace))
        self.units = {n: units_of.get(src, "") for n, src in mapping.items()}
        self._cache: dict[str, np.ndarray] = {}

    def _ordered(self, trace) -> Iterator[str]:
        back = {src: n for n, src in self._map.items()}
        for name in _names(trace):
            if name in back:
                yield back[name]

    def __getitem__(self, name: str):
        if name not in self._map:
            raise KeyError(f"{self.path}: pantograph {self.group!r} has no column {name!r}")
        if name == "controller":
            if name not in self._cache:
                self._cache[name] = group_controllers(self._trace[self._map[name]], self.group)
            return self._cache[name]
        return self._trace[self._map[name]]

    def __contains__(self, name: object) -> bool:
        return name in self._map

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def source(self, name: str) -> str:
        """The grouped trace's column behind `name` (`z_head` -> `trail.z_head`)."""
        return self._map[name]


def pantograph_model(plant_model: Mapping | None, group: str) -> dict:
    """The description of pantograph `group` as a single-pantograph plant would give it
    (ChannelGroup.model): from the plant's describe() `groups` entry of that name (a list of
    {"name", "model"} or a table name -> model), else the plant's own description."""
    model = dict(plant_model or {})
    groups = model.get("groups")
    if isinstance(groups, Mapping) and isinstance(groups.get(group), Mapping):
        return dict(groups[group])
    if isinstance(groups, (list, tuple)):
        for g in groups:
            if isinstance(g, Mapping) and g.get("name") == group and isinstance(g.get("model"), Mapping):
                return dict(g["model"])
    return model


def has_statistics(summary: Mapping) -> bool:
    """Whether a summary holds the analysis (a single pantograph's contact_force block, or a
    grouped run's pantographs): a run stopped before its report has neither."""
    return "contact_force" in summary or bool(summary.get("pantographs"))
