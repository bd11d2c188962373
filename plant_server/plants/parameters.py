"""Which scenario parameters a plant uses: every model declares its own keys, and a key the chosen
model does not use is an error naming the key (its full path) and the model it belongs to,
before anything is built (launch.build_plant), the same way on every model:

- plant.overrides: the pantograph set's parameters (models/pantograph/params.py);
- plant.catenary_params: the catenary's: the analytic one's (models/catenary.py), a named
  catenary's (its table in data/catenaries.toml, the static FE model's settings and the lumped
  damper), an 'fe:' catenary's (models/fe/params.py); a pantograph with a modal catenary mass
  tuned to a named catenary's lowest mode passes them to the FE modal analysis too, which
  takes fewer (models/fe/modes.py);
- plant.actuator_params: the air spring's (models/actuator.py); the ideal actuators' bandwidth
  (models/bandwidth.py: bandwidth_hz, bandwidth_order, bandwidth_zeta).
"""
from __future__ import annotations

import difflib

from plant_server.models.actuator import ACTUATOR_PARAMS
from plant_server.models.bandwidth import BANDWIDTH_PARAMS
from plant_server.models.catenary import ANALYTIC_KEYS, FE_NAMES

__all__ = ["plant_parameter_problems", "pantograph_parameter_problems", "catenary_parameters"]

LUMPED_DAMPER = ("damping", "damping_factor")  # the lumped plant's catenary damper (models/catenary.py)
# the ideal actuators deliver their force through a declared bandwidth (models/bandwidth.py)
ACTUATOR_KEYS = {"air-spring": ACTUATOR_PARAMS, "frame": BANDWIDTH_PARAMS, "head": BANDWIDTH_PARAMS, "none": ()}


def catenary_parameters(name: str) -> tuple[str, tuple[str, ...]]:
    """(what it is, the plant.catenary_params keys it uses) of catenary `name`; ValueError: unknown."""
    if name == "analytic":
        return "the analytic catenary", ANALYTIC_KEYS
    if name.startswith("fe:"):
        from plant_server.models.fe.params import FE_SETTINGS, WIRE_KEYS, known_fe_catenaries
        if name[3:] not in known_fe_catenaries():
            raise ValueError(f"unknown FE catenary {name!r}; known: "
                             f"{', '.join('fe:' + n for n in known_fe_catenaries())}")
        return f"the FE catenary {name!r}", tuple(sorted({*FE_SETTINGS, *WIRE_KEYS, "rayleigh_alpha",
                                                          "rayleigh_beta"}))
    if name not in FE_NAMES:
        raise ValueError(f"unknown catenary {name!r}; allowed: 'analytic', {', '.join(map(repr, FE_NAMES))}, "
                         "or 'fe:<name>'")
    from plant_server.models.fe import static
    table = {k for k in static.load_catenary_params(name) if k not in ("name", "description")}
    keys = {*table, *static.REQUIRED, *static.DEFAULTS, "steady_arm_stiffness", "presag", "presag_design_force",
            *LUMPED_DAMPER}
    return f"catenary {name!r}", tuple(sorted(keys))


def _modal_keys() -> set[str]:
    """What the FE modal analysis takes (models/fe/modes.py: it leaves out NOT_MODAL)."""
    from plant_server.models.fe.modes import NOT_MODAL
    from plant_server.models.fe.params import FE_SETTINGS, WIRE_KEYS
    return {*FE_SETTINGS, *WIRE_KEYS, "rayleigh_alpha", "rayleigh_beta", *NOT_MODAL}


def _owners(key: str, catenary: str) -> str:
    """' (a parameter of the analytic catenary)' when another kind of catenary takes `key`."""
    others = [n for n in ("analytic", *FE_NAMES, "fe:" + FE_NAMES[0]) if n != catenary]
    for other in others:
        label, keys = catenary_parameters(other)
        if key in keys:
            return f" (a parameter of {label})" if other == "analytic" else \
                f" (a parameter of the {'FE' if other.startswith('fe:') else 'named'} catenaries)"
    return ""


def _near(key: str, keys) -> str:
    close = difflib.get_close_matches(key, list(keys), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def plant_parameter_problems(plant) -> list[str]:
    """Every key of plant.overrides, plant.catenary_params and plant.actuator_params the chosen
    models do not use (plant: config.types.PlantCfg), each with its key path."""
    from plant_server.models.pantograph.params import load_params, parameter_names
    problems, modal = [], False
    try:
        names = parameter_names(plant.model)
        modal = load_params(plant.model).modal
    except (ValueError, KeyError, FileNotFoundError) as e:
        problems.append(f"plant.model: {e}")
        names = None
    for key in plant.overrides if names is not None else ():
        if key not in names:
            problems.append(f"plant.overrides.{key}: not a parameter of pantograph {plant.model!r}{_near(key, names)}; "
                            f"its parameters: {', '.join(names)}")
    try:
        label, keys = catenary_parameters(plant.catenary)
    except ValueError as e:
        return problems + [f"plant.catenary: {e}"]
    mode_given = {"catenary_mode_hz", "m_c"} & set(plant.overrides)
    modal_keys = _modal_keys() if modal and not mode_given and plant.catenary in FE_NAMES else None
    for key in plant.catenary_params:
        if key not in keys:
            problems.append(f"plant.catenary_params.{key}: not a parameter of {label}{_owners(key, plant.catenary)}"
                            f"{_near(key, keys)}; its parameters: {', '.join(keys)}")
        elif modal_keys is not None and key not in modal_keys:
            problems.append(f"plant.catenary_params.{key}: pantograph {plant.model!r} tunes its modal catenary mass "
                            f"to the lowest mode of {label}, whose FE modal analysis does not take {key!r}; give "
                            "the mode in plant.overrides.catenary_mode_hz (Hz), or leave the key out")
    act_keys = ACTUATOR_KEYS.get(plant.actuator, ())
    for key in plant.actuator_params:
        if key not in act_keys:
            where = (f"its parameters: {', '.join(act_keys)}{_near(key, act_keys)}" if act_keys else
                     f"it has none; the air spring's (actuator = \"air-spring\") are: {', '.join(ACTUATOR_PARAMS)}, "
                     f"the ideal actuators' (frame, head): {', '.join(BANDWIDTH_PARAMS)}")
            problems.append(f"plant.actuator_params.{key}: not a parameter of actuator {plant.actuator!r}; {where}")
    return problems


def pantograph_parameter_problems(plant) -> list[str]:
    """plant_parameter_problems for each `[[plant.pantographs]]` entry whose model keys differ from
    [plant]'s (those are checked once, as [plant]'s), each named by its path
    (`plant.pantographs[1].overrides.KEY`); the shared catenary's keys are [plant]'s."""
    import dataclasses
    problems = []
    own = ("model", "overrides", "actuator", "actuator_params")
    for i, pg in enumerate(plant.pantographs):
        if all(getattr(pg, k) == getattr(plant, k) for k in own):
            continue
        one = dataclasses.replace(plant, catenary_params={}, **{k: getattr(pg, k) for k in own})
        for text in plant_parameter_problems(one):
            if text.startswith(tuple(f"plant.{k}" for k in own)):
                problems.append(f"plant.pantographs[{i}].{text.removeprefix('plant.')}")
    return problems
