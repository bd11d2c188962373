"""Which FMU variable is fed by which measurement, which one answers which control, and which
parameters start where: decided from the FMU's model description and the plant's WELCOME.

Pure: no FMPy here, the variables come in as (name, causality, type, value reference) tuples,
so the rules are testable without an FMU. Inputs and outputs match by name; `inputs` and
`outputs` in [controller.params] map the rest explicitly ({FMU_NAME = "PLANT_NAME"}); every
other parameter is the start value of an FMU parameter of that name.
"""
from __future__ import annotations

from dataclasses import dataclass

REAL_TYPES = ("Real", "Float64")           # FMI 2.0, FMI 3.0 names of a double
START_TYPES = REAL_TYPES + ("Integer", "Int32", "Boolean")
PARAMETER_CAUSALITIES = ("parameter", "structuralParameter")


class BindingError(ValueError):
    """An FMU that does not fit the plant or its parameters; the message says what to change."""


@dataclass(frozen=True)
class Variable:
    name: str
    causality: str
    type: str
    vr: int


@dataclass(frozen=True)
class Start:
    var: Variable
    value: float | int | bool


@dataclass(frozen=True)
class Binding:
    input_vrs: tuple[int, ...]      # FMU input value references, in the order of ...
    input_index: tuple[int, ...]    # ... these measurement indices
    output_vrs: tuple[int, ...]     # FMU output value references, one per control, in control order


def split_params(params: dict) -> tuple[dict, dict, dict]:
    """(inputs mapping, outputs mapping, start values) from [controller.params]."""
    params = dict(params)
    maps = []
    for key in ("inputs", "outputs"):
        m = params.pop(key, None) or {}
        if not isinstance(m, dict) or not all(isinstance(v, str) for v in m.values()):
            raise BindingError(f"{key} must be a table {{FMU_VARIABLE = \"PLANT_SIGNAL\"}}, got {m!r}")
        maps.append(dict(m))
    return maps[0], maps[1], params


def starts_for(fmu: str, variables: list[Variable], values: dict) -> list[Start]:
    """The start values, each checked against an FMU parameter of that name and type."""
    by_name = {v.name: v for v in variables}
    params = sorted(v.name for v in variables if v.causality in PARAMETER_CAUSALITIES)
    out = []
    for name, value in values.items():
        var = by_name.get(name)
        if var is None or var.causality not in PARAMETER_CAUSALITIES:
            raise BindingError(f"FMU {fmu}: no parameter {name!r} to set; its parameters: "
                               f"{', '.join(params) or '(none)'}")
        if var.type not in START_TYPES:
            raise BindingError(f"FMU {fmu}: parameter {name!r} is of type {var.type}; only "
                               f"{', '.join(START_TYPES)} parameters can be set")
        if isinstance(value, bool) != (var.type == "Boolean") or not isinstance(value, (int, float)) or (
                var.type in ("Integer", "Int32") and not isinstance(value, int)):
            raise BindingError(f"FMU {fmu}: parameter {name!r} ({var.type}) cannot take {value!r}")
        out.append(Start(var, value))
    return out


def bind(fmu: str, variables: list[Variable], measurements: list[str], controls: list[str],
         inputs: dict, outputs: dict) -> Binding:
    """Feed every FMU input from a measurement and take every control from an FMU output."""
    fmu_in = [v for v in variables if v.causality == "input"]
    fmu_out = {v.name: v for v in variables if v.causality == "output"}
    for key, mapping, names, pool in (("inputs", inputs, measurements, {v.name for v in fmu_in}),
                                      ("outputs", outputs, controls, set(fmu_out))):
        for fmu_name, plant_name in mapping.items():
            if fmu_name not in pool:
                raise BindingError(f"FMU {fmu}: {key} maps {fmu_name!r}, which is not one of its "
                                   f"{key}: {', '.join(sorted(pool)) or '(none)'}")
            if plant_name not in names:
                raise BindingError(f"FMU {fmu}: {key} maps {fmu_name!r} to {plant_name!r}, which the plant "
                                   f"does not have; it offers: {', '.join(names)}")
    vrs, index = [], []
    for v in fmu_in:
        source = inputs.get(v.name, v.name)
        if source not in measurements:
            raise BindingError(f"FMU {fmu}: input {v.name!r} matches no measurement; map it in "
                               f"[controller.params] inputs = {{{v.name} = \"MEASUREMENT\"}}; the plant "
                               f"measures: {', '.join(measurements)}")
        _check_real(fmu, v)
        vrs.append(v.vr)
        index.append(measurements.index(source))
    to_control = {c: f for f, c in outputs.items()}
    out_vrs = []
    for c in controls:
        name = to_control.get(c, c)
        var = fmu_out.get(name)
        if var is None:
            raise BindingError(f"FMU {fmu}: no output gives the control {c!r}; map one in "
                               f"[controller.params] outputs = {{FMU_OUTPUT = \"{c}\"}}; its outputs: "
                               f"{', '.join(sorted(fmu_out)) or '(none)'}")
        _check_real(fmu, var)
        out_vrs.append(var.vr)
    return Binding(tuple(vrs), tuple(index), tuple(out_vrs))


def _check_real(fmu: str, v: Variable) -> None:
    if v.type not in REAL_TYPES:
        raise BindingError(f"FMU {fmu}: {v.causality} {v.name!r} is of type {v.type}; plant signals "
                           "are doubles (Real / Float64)")


def check_step(fmu: str, dt: float, fixed_internal: float | None) -> None:
    """The communication step is the plant's dt: an FMU with a fixed internal step must fit
    a whole number of them into it."""
    if fixed_internal is None:
        return
    h = float(fixed_internal)
    n = round(dt / h)
    if h <= 0.0 or n < 1 or abs(n * h - dt) > 1e-9 * dt:
        raise BindingError(f"FMU {fmu}: it steps internally at {h:g} s and cannot advance by the plant's "
                           f"dt = {dt:g} s (not a whole multiple); set run.dt to a multiple of {h:g} s")
