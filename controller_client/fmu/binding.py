"""Which FMU variable is fed by which measurement, which one answers which control, and which
parameters start where: decided from the FMU's model description and the plant's WELCOME.

Pure: no FMPy here, the variables come in as Variable records, so the rules are testable
without an FMU. Inputs and outputs match by name; `inputs` and `outputs` in
[controller.params] map the rest explicitly ({FMU_NAME = "PLANT_NAME"}); every other
parameter is the start value of an FMU parameter of that name. An input no measurement feeds
keeps its start value (an exporter's FMU often has mode switches or spare ports): the binding
lists them, and the run's notes say so.

Plant signals are doubles. A value crosses the boundary only where the conversion is exact:
an FMU output of a narrower type (Float32, the integers up to 32 bits, Boolean) gives a control
exactly; a measurement goes only into a Real / Float64 input (a double does not fit an Int32
or a Float32 without rounding); Int64 / UInt64, enumerations, strings, binaries and clocks are
refused by name, as are array variables.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

REAL_TYPES = ("Real", "Float64")           # FMI 2.0, FMI 3.0 names of a double
# Integer types whose every value is a double exactly (FMI 2.0 Integer is 32 bits), with their range.
INT_RANGES = {"Integer": (-2**31, 2**31 - 1), "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
              "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1), "Int8": (-128, 127), "UInt8": (0, 255)}
# Types an output can give a control from, exactly (a float32 is a double; so is every int of INT_RANGES).
EXACT_TO_DOUBLE = REAL_TYPES + ("Float32", "Boolean") + tuple(INT_RANGES)
START_TYPES = EXACT_TO_DOUBLE + ("Int64", "UInt64")
PARAMETER_CAUSALITIES = ("parameter", "structuralParameter")


class BindingError(ValueError):
    """An FMU that does not fit the plant or its parameters; the message says what to change."""


@dataclass(frozen=True)
class Variable:
    name: str
    causality: str
    type: str
    vr: int
    start: str | None = None   # as the model description writes it
    array: bool = False        # FMI 3.0 <Dimension>: not a scalar


@dataclass(frozen=True)
class Start:
    var: Variable
    value: float | int | bool


@dataclass(frozen=True)
class Binding:
    input_vrs: tuple[int, ...]      # FMU input value references, in the order of ...
    input_index: tuple[int, ...]    # ... these measurement indices
    output_vrs: tuple[int, ...]     # FMU output value references, one per control, in control order
    output_types: tuple[str, ...] = ()   # their FMI types (all Real/Float64 when empty)
    unfed: tuple[Variable, ...] = ()     # inputs no measurement feeds: they keep their start values
    unfed_why: tuple[str, ...] = ()      # per unfed input, why (no such measurement, or its type)

    def notes(self, fmu: str) -> list[str]:
        """What the run's notes say about this binding (nothing when every input is fed)."""
        if not self.unfed:
            return []
        kept = ", ".join(f"{v.name} = {v.start if v.start is not None else '(none given)'}{why}"
                         for v, why in zip(self.unfed, self.unfed_why))
        head = (f"FMU {fmu}: no input is fed by the plant" if not self.input_vrs else
                f"FMU {fmu}: {len(self.unfed)} input(s) not fed by the plant")
        return [f"{head}; they keep their start values: {kept} (map one in [controller.params] "
                "inputs = {FMU_INPUT = \"MEASUREMENT\"})"]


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
                               f"{', '.join(params) or '(none)'} (every key of [controller.params] but inputs "
                               "and outputs sets an FMU parameter: a table written for another controller does "
                               "not fit; --set controller.params={} empties it)")
        if var.type not in START_TYPES or var.array:
            raise BindingError(f"FMU {fmu}: parameter {name!r} is {'an array of ' if var.array else 'of type '}"
                               f"{var.type}; only scalar {', '.join(START_TYPES)} parameters can be set")
        out.append(Start(var, _start_value(fmu, var, value)))
    return out


def _start_value(fmu: str, var: Variable, value):
    """`value` as the parameter's type takes it, exactly, or a BindingError that says why not."""
    bad = BindingError(f"FMU {fmu}: parameter {var.name!r} ({var.type}) cannot take {value!r}")
    if var.type == "Boolean":
        if not isinstance(value, bool):
            raise bad
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad
    if var.type in REAL_TYPES:
        return float(value)
    if var.type == "Float32":
        single = struct.unpack("f", struct.pack("f", float(value)))[0] if abs(value) < 3.4e38 else None
        if single != value:
            nearest = "" if single is None else f"; the nearest Float32 is {single!r}: give that to take it"
            raise BindingError(f"FMU {fmu}: parameter {var.name!r} is Float32, which holds {value!r} only "
                               f"rounded{nearest}")
        return single
    if not isinstance(value, int):
        raise bad
    lo, hi = INT_RANGES.get(var.type) or ((-2**63, 2**63 - 1) if var.type == "Int64" else (0, 2**64 - 1))
    if not lo <= value <= hi:
        raise BindingError(f"FMU {fmu}: parameter {var.name!r} ({var.type}) takes {lo}..{hi}, not {value}")
    return value


def bind(fmu: str, variables: list[Variable], measurements: list[str], controls: list[str],
         inputs: dict, outputs: dict) -> Binding:
    """Feed the FMU inputs that measurements match (by name or `inputs`) and take every control
    from an FMU output (by name or `outputs`); the other inputs keep their start values."""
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
    vrs, index, unfed, why = [], [], [], []
    for v in fmu_in:
        source = inputs.get(v.name, v.name)
        if source not in measurements:
            unfed.append(v)
            why.append("")
            continue
        if v.type not in REAL_TYPES or v.array:
            what = f"an array of {v.type}" if v.array else v.type
            if v.name in inputs:  # asked for by the user: refused, by name
                raise BindingError(f"FMU {fmu}: inputs maps {v.name!r} ({what}) to the measurement {source!r}, "
                                   f"a double, which {what} does not hold exactly; only Real / Float64 inputs "
                                   f"take measurements (leave {v.name!r} unmapped: it keeps its start value)")
            unfed.append(v)
            why.append(f" (named like the measurement {source!r}, but {what}: a double does not convert exactly)")
            continue
        vrs.append(v.vr)
        index.append(measurements.index(source))
    to_control = {c: f for f, c in outputs.items()}
    out_vrs, out_types = [], []
    for c in controls:
        name = to_control.get(c, c)
        var = fmu_out.get(name)
        if var is None:
            hint = f"; its inputs {', '.join(v.name for v in unfed)} are fed by nothing either" if unfed else ""
            raise BindingError(f"FMU {fmu}: no output gives the control {c!r}; map one in "
                               f"[controller.params] outputs = {{FMU_OUTPUT = \"{c}\"}}; its outputs: "
                               f"{', '.join(sorted(fmu_out)) or '(none)'}{hint}")
        if var.type not in EXACT_TO_DOUBLE or var.array:
            what = f"an array of {var.type}" if var.array else var.type
            raise BindingError(f"FMU {fmu}: output {var.name!r} is {what}, which no double control holds exactly; "
                               f"a control comes from a scalar {', '.join(EXACT_TO_DOUBLE)} output")
        out_vrs.append(var.vr)
        out_types.append(var.type)
    return Binding(tuple(vrs), tuple(index), tuple(out_vrs), tuple(out_types), tuple(unfed), tuple(why))
