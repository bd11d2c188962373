"""One controller per pantograph: the scenario's `[controllers.GROUP]` tables (each with the
keys of `[controller]`: name, params) and the `group` of `[[standby]]` and `[[swap]]` entries.

`[controller]` on a grouped plant is ONE controller answering every channel under its full
name; `[controllers.GROUP]` gives each channel group (pantograph, plants/groups.py) its own.
The two are exclusive. With `[controllers.*]` every `[[standby]]` and `[[swap]]` says its
`group`; without, none may. Whether the groups are the plant's is checked once the plant is
built (`group_problems`): loading a scenario builds no plant.
"""
from __future__ import annotations

from typing import Any

from plant_server.config.schema import Checker
from plant_server.plants.groups import check_group_name

SECTION = "controllers"


def group_controllers(c: Checker) -> dict[str, dict[str, Any]]:
    """{group: {"name": ..., "params": {...}}} from `[controllers.GROUP]`, in file order; {} without."""
    tables = c.table_at(SECTION)
    if tables and SECTION in c.raw and "controller" in c.raw:
        c.problem("controllers: give [controller] (one controller for every channel) or [controllers.GROUP] "
                  "tables (one controller per pantograph), not both")
    out: dict[str, dict[str, Any]] = {}
    for group, table in tables.items():
        path = f"{SECTION}.{group}"
        if (why := check_group_name(group)) is not None:
            c.problem(f"{path}: {why}")
            continue
        if not isinstance(table, dict):
            c.problem(f"{path}: expected a table [{path}] with name and params, got {table!r}")
            continue
        e = c.entry(path, table, ("name", "params"))
        out[group] = {"name": e.string("name", "passive"), "params": e.table("params")}
    return out


def check_entry_groups(c: Checker, by_group: dict, standby: tuple, swaps: tuple) -> None:  # by_group: ControllerCfg
    """`group` on [[standby]] and [[swap]]: required (and one of [controllers.*]) with them, absent without."""
    entries = [(f"standby[{i}]", s) for i, s in enumerate(standby)] + [(f"swap[{i}]", s) for i, s in enumerate(swaps)]
    groups = ", ".join(by_group)
    for path, entry in entries:
        if entry is None:
            continue
        if not by_group and entry.group is not None:
            c.problem(f"{path}.group: {entry.group!r} names a pantograph's controller, but the scenario has no "
                      "[controllers.GROUP] tables (one controller per pantograph); drop 'group' or add them")
        elif by_group and entry.group is None:
            c.problem(f"{path}.group: missing; with [controllers.GROUP] tables every entry says whose controller "
                      f"it is (one of {groups})")
        elif by_group and entry.group not in by_group:
            c.problem(f"{path}.group: {entry.group!r} has no [controllers.{entry.group}] table (groups: {groups})")
    for group, ctl in by_group.items():
        names = [ctl.name] + [s.name for s in standby if s is not None and s.group == group]
        if len(set(names)) != len(names):
            c.problem(f"standby: controller names must be unique within group {group!r}, got {', '.join(names)}")


def group_problems(by_group: dict, plant_groups: tuple[str, ...]) -> list[str]:
    """The scenario's [controllers.GROUP] against the plant's groups (plant order)."""
    if not by_group:
        return []
    if not plant_groups:
        return [f"controllers: [controllers.{next(iter(by_group))}] needs a plant with several pantographs "
                "([[plant.pantographs]]); this plant has one: use [controller]"]
    problems = [f"controllers.{g}: the plant has no pantograph {g!r} (its groups: {', '.join(plant_groups)})"
                for g in by_group if g not in plant_groups]
    problems += [f"controllers: pantograph {g!r} has no controller; add a [controllers.{g}] table"
                 for g in plant_groups if g not in by_group]
    return problems
