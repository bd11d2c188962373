"""What an FMU file is, from its modelDescription.xml alone: no extraction, no native code.

This is what the scenario check reads in the plant's process (the FMU's binary runs only
where the controller runs), and what refuses, with its reason, an FMU pantocosim cannot
drive: FMI 1.0, an FMU without a co-simulation interface (model exchange, or FMI 3.0
Scheduled Execution only), one without a binary for this platform.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from controller_client.fmu.binding import Variable


def fmpy_modules():
    try:
        import fmpy
        from fmpy import fmi2, fmi3
    except ImportError:
        raise ImportError("FMU controllers need FMPy: pip install 'pantocosim[fmi]'") from None
    return fmpy, fmi2, fmi3


class FMURefused(ValueError):
    """An FMU that is not one pantocosim can run; the message names it and says why and what to do."""


@dataclass(frozen=True)
class FMUDescription:
    path: Path
    label: str                       # the file name, as messages name it
    fmi3: bool
    model: object                    # FMPy's ModelDescription
    variables: tuple[Variable, ...]
    fixed_internal_step: float | None
    default_step: float | None


def describe_fmu(path: str | Path) -> FMUDescription:
    fmpy, _, _ = fmpy_modules()
    path = Path(path)
    label = path.name
    if not path.is_file():
        raise FMURefused(f"FMU {path}: no such file")
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as e:  # a zip that is no FMU, a broken modelDescription.xml, ...
        raise FMURefused(f"FMU {path}: cannot read its model description: {e}") from None
    version = str(md.fmiVersion)
    if version.startswith("1"):
        raise FMURefused(f"FMU {label} is an FMI {version} FMU; pantocosim runs FMI 2.0 and 3.0 co-simulation "
                         "FMUs (FMI 1.0 has other function names and semantics): export it as FMI 2.0 or 3.0 "
                         "co-simulation")
    if not version.startswith(("2", "3")):
        raise FMURefused(f"FMU {label} declares fmiVersion {version!r}; pantocosim runs FMI 2.0 and 3.0")
    if md.coSimulation is None:
        has = [name for name, iface in (("Model Exchange", md.modelExchange),
                                        ("Scheduled Execution", getattr(md, "scheduledExecution", None))) if iface]
        if has == ["Scheduled Execution"]:
            why = ("only Scheduled Execution (model partitions the importer activates by clock), which "
                   "pantocosim does not drive")
        elif has:
            why = f"only {' and '.join(has)} (pantocosim does not integrate an FMU itself)"
        else:
            why = "no interface at all"
        raise FMURefused(f"FMU {label} has no Co-Simulation interface: it offers {why}; export it for "
                         "Co-Simulation")
    platforms = fmpy.supported_platforms(str(path))
    if fmpy.platform not in platforms and (fmpy.platform_tuple not in platforms):
        raise FMURefused(f"FMU {label} has no binary for this platform ({fmpy.platform_tuple}); it has: "
                         f"{', '.join(p for p in platforms if p not in ('c-code',)) or 'none'}"
                         + ("; its source code (c-code) is not compiled by pantocosim" if "c-code" in platforms
                            else ""))
    variables = tuple(Variable(v.name, v.causality, v.type, v.valueReference, v.start, bool(v.dimensions))
                      for v in md.modelVariables)
    fixed = getattr(md.coSimulation, "fixedInternalStepSize", None)
    default = md.defaultExperiment.stepSize if md.defaultExperiment else None
    return FMUDescription(path=path, label=label, fmi3=version.startswith("3"), model=md, variables=variables,
                          fixed_internal_step=float(fixed) if fixed is not None else None,
                          default_step=float(default) if default is not None else None)
