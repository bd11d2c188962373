"""Which lanes a run has, which lane a controller's HELLO joins (protocol/SPEC.md §4.2
`group`, §4.3 `group`) and which roster an admin's SWAP for a group goes to.

- A plant without groups, or a grouped plant run with one controller for all channels
  (`ServeOptions.per_group` false: `[controller]` in the scenario, a v1 HELLO): one lane of
  every channel under their full names, the plant's `describe()` as the model.
- A grouped plant with `per_group`: one lane per ChannelGroup (plant order), its channels with
  the `GROUP.` prefix stripped (`contact_force`, `force`: a single-pantograph controller works
  unchanged), the group's own model.

Mixing the two is refused at the handshake: a HELLO without `group` on a run with one
controller per group, or with `group` on a run with one controller for all channels.
"""
from __future__ import annotations

from typing import Callable

from protocol.messages import ControlSignal, Hello, Reject, Signal

from plant_server.plants.groups import HasGroups, split_qualified
from plant_server.serving.lane import Lane
from plant_server.serving.options import ServeOptions


def lanes_of(plant, measurements: tuple[Signal, ...], controls: tuple[ControlSignal, ...], model: dict,
             options: ServeOptions, rec, current_step: Callable[[], int], on_open: Callable[[], None],
             arrived) -> list[Lane]:
    groups = plant_groups(plant)
    if not options.per_group or not groups:
        return [Lane(None, measurements, controls, model, options, rec, current_step, on_open, arrived)]
    lanes = []
    for g in groups:
        meas = tuple(Signal(split_qualified(measurements[i].name)[1], measurements[i].unit) for i in g.measurements)
        ctrl = tuple(ControlSignal(split_qualified(c.name)[1], c.unit, c.lo, c.hi)
                     for c in (controls[j] for j in g.controls))
        lanes.append(Lane(g.name, meas, ctrl, dict(g.model), options, rec, current_step, on_open, arrived,
                          meas_index=tuple(g.measurements), ctrl_index=tuple(g.controls), n_controls=len(controls)))
    return lanes


def plant_groups(plant) -> tuple:
    """The plant's channel groups; () for a plant without (one group: every channel)."""
    return tuple(plant.groups) if isinstance(plant, HasGroups) else ()


def lane_for(hello: Hello, lanes: list[Lane], group_names: tuple[str, ...]) -> Lane | Reject:
    """The lane a controller's HELLO joins, or the REJECT (code `group`) that says why none."""
    if lanes[0].group is None:  # one controller for every channel
        if hello.group is None:
            return lanes[0]
        if group_names:
            return Reject("group", f"this run has one controller for all channels ({', '.join(group_names)} "
                          "under their full names, [controller] in the scenario): connect without a group "
                          "(no --group), or run the scenario with [controllers.GROUP] tables")
        return Reject("group", f"this plant has no channel groups (one pantograph), so there is no group "
                      f"{hello.group!r}; connect without a group (no --group)")
    names = ", ".join(lane.group for lane in lanes)
    if hello.group is None:
        return Reject("group", f"this run has one controller per pantograph (groups {names}): a controller for "
                      "all channels cannot join it; connect with a group (controller-client --group NAME)")
    for lane in lanes:
        if lane.group == hello.group:
            return lane
    return Reject("group", f"this plant has no group {hello.group!r}; its groups are {names}")


def roster_for_swap(group: str | None, lanes: list[Lane], group_names: tuple[str, ...]):
    """The roster a SWAP for `group` goes to, or why there is none (SWAP_RESULT's reason)."""
    if lanes[0].group is None:  # one controller for every channel
        if group is None:
            return lanes[0].roster
        return (f"this run has one controller for all channels: a swap names no group (got {group!r})"
                if group_names else f"this plant has no channel groups: there is no group {group!r}")
    names = ", ".join(lane.group for lane in lanes)
    if group is None:
        return f"this run has one controller per group ({names}): say which group's controller to swap (--group)"
    lane = next((lane for lane in lanes if lane.group == group), None)
    return lane.roster if lane is not None else f"this plant has no group {group!r}; its groups are {names}"
