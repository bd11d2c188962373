"""How one FMU fits one plant: its start values, its binding to the plant's signals, its step
against dt, and the notes a run prints about it. From the model description alone (pure over
description.py), so the plant's scenario check and the controller's reset decide the same.
"""
from __future__ import annotations

from dataclasses import dataclass

from controller_client.fmu.binding import Binding, BindingError, Start, bind, split_params, starts_for
from controller_client.fmu.description import FMUDescription, FMURefused, describe_fmu
from controller_client.fmu.step import step_notes


@dataclass(frozen=True)
class Fit:
    starts: tuple[Start, ...]
    binding: Binding
    notes: tuple[str, ...]


def fit(d: FMUDescription, params: dict, measurements: list[str], controls: list[str], dt: float) -> Fit:
    """BindingError when the FMU cannot serve this plant with these parameters."""
    inputs, outputs, start_values = split_params(params)
    starts = starts_for(d.label, list(d.variables), start_values)
    notes = step_notes(d.label, dt, d.fixed_internal_step, d.default_step)
    binding = bind(d.label, list(d.variables), measurements, controls, inputs, outputs)
    return Fit(tuple(starts), binding, tuple(notes + binding.notes(d.label)))


def plant_check(path: str, params: dict, model: dict) -> tuple[list[str], list[str]]:
    """(problems, notes) of the FMU at `path` with `params` for the plant `model` describes
    (WELCOME's model: measurements, controls, dt). Reads modelDescription.xml only: the
    FMU's binary is not loaded here (the plant's process checks; the controller's runs it)."""
    try:
        d = describe_fmu(path)
        f = fit(d, params, [m[0] for m in model.get("measurements", [])],
                [c[0] for c in model.get("controls", [])], float(model.get("dt", 0.001)))
    except (FMURefused, BindingError) as e:
        return [str(e)], []
    except ImportError as e:
        return [str(e)], []
    return [], list(f.notes)
