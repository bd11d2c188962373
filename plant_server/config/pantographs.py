"""`[[plant.pantographs]]`: several pantographs on one FE catenary (issue #27), one table each,
leading first. Each names its channel group and says how far behind the leading one it runs;
its model keys default to `[plant]`'s (`[plant.actuator_params]` only with [plant]'s actuator):

    [[plant.pantographs]]
    name = "lead"
    [[plant.pantographs]]
    name = "trail"
    position = 200.0          # m behind the leading pantograph
    preload = 90.0            # any of model, preload, actuator, direction, overrides, actuator_params

Without the array the plant has one pantograph, `[plant]`'s, exactly as before.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from plant_server.config.schema import Checker
from plant_server.plants.groups import check_group_name

__all__ = ["PantographCfg", "pantographs_cfg", "PANTOGRAPH_KEYS"]

PANTOGRAPH_KEYS = ("name", "position", "model", "preload", "actuator", "direction", "overrides", "actuator_params")


@dataclass(frozen=True)
class PantographCfg:
    """One `[[plant.pantographs]]` table, every key filled in (from `[plant]` where not given)."""
    name: str
    position: float
    model: str
    preload: float | None
    actuator: str
    direction: str
    overrides: dict[str, float] = field(default_factory=dict)
    actuator_params: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict:
        """The keywords plants.fe.make_fe_plant takes for it (`pantographs=`)."""
        return {"name": self.name, "position": self.position, "model": self.model, "preload": self.preload,
                "actuator": self.actuator, "direction": self.direction, "overrides": dict(self.overrides),
                "actuator_params": dict(self.actuator_params)}


def pantographs_cfg(c: Checker, plant: dict, defaults, *, actuators, directions) -> tuple[PantographCfg, ...]:
    """The `[[plant.pantographs]]` of the raw `[plant]` table, each problem reported to `c` with
    its key path (`plant.pantographs[1].position`); `defaults`: the PlantCfg of [plant] itself."""
    raw = plant.get("pantographs")
    if raw is None:
        return ()
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        c.problem("plant.pantographs: expected [[plant.pantographs]] tables (name, position, ...), at least one")
        return ()
    out, seen = [], {}
    for i, table in enumerate(raw):
        path = f"plant.pantographs[{i}]"
        e = c.entry(path, table, PANTOGRAPH_KEYS)
        name = e.string("name", None, required=True)
        if name is not None:
            if (why := check_group_name(name)) is not None:
                c.problem(f"{path}.name: {why}")
            elif name in seen:
                c.problem(f"{path}.name: {name!r} is already plant.pantographs[{seen[name]}]'s; each pantograph "
                          "needs its own name (its channels are NAME.contact_force, NAME.force, ...)")
            else:
                seen[name] = i
        position = e.number("position", 0.0, lo=0.0, unit="m")
        if i == 0 and position != 0.0:
            c.problem(f"{path}.position: the first (leading) pantograph is at 0 m, got {position:g} m; "
                      "positions are metres behind it, leading first")
        elif i and out and position <= out[-1].position:
            c.problem(f"{path}.position: {position:g} m must be more than plant.pantographs[{i - 1}]'s "
                      f"{out[-1].position:g} m (leading first, each further behind)")
        out.append(PantographCfg(
            name=name or f"pantograph{i}", position=position, model=e.string("model", defaults.model),
            preload=e.number("preload", defaults.preload, lo=0.0, hi=500.0, unit="N"),
            actuator=e.choice("actuator", defaults.actuator, actuators),
            direction=e.choice("direction", defaults.direction, directions),
            overrides=e.number_table("overrides") if "overrides" in table else dict(defaults.overrides),
            actuator_params=(e.table("actuator_params") if "actuator_params" in table
                             else _inherited_params(table, defaults))))
    return tuple(out)


def _inherited_params(table: dict, defaults) -> dict:
    """[plant.actuator_params] belong to [plant]'s actuator: a pantograph with another actuator
    of its own does not take them."""
    if table.get("actuator", defaults.actuator) != defaults.actuator:
        return {}
    return dict(defaults.actuator_params)
