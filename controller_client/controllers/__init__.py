"""Controllers by name, and loading a user's own: 'path/to/file.py:Class' or 'pkg.mod:Class'.

A controller is a small object with reset(welcome) and __call__(k, y) -> u. It learns
everything about the plant from the WELCOME message, never from plant code.

Naming 'file.py:Class' or 'pkg.mod:Class' imports that file or module, which runs its code:
a scenario that names one is code, not data; so is 'fmu:ctrl.fmu' (its binary is loaded where
the controller runs; checking it reads only its model description). Only a class with the controller contract
(controller.Controller) is accepted, so that a scenario cannot call any other function of an
importable module ('os:system') with its parameters.
"""
from __future__ import annotations

import difflib
import importlib
import importlib.util
import inspect
from pathlib import Path

from controller_client.controller import Controller

from .inertia import Inertia
from .lqr import LQR
from .lqr_actuator import LQRActuator
from .lqr_tv import LQRTimeVarying
from .passive import Passive
from .pd import PD
from .pid import PIDIdeal
from .signature import parameter_problems

REGISTRY: dict[str, type] = {
    "passive": Passive,
    "pd": PD,
    "pid-ideal": PIDIdeal,
    "inertia": Inertia,
    "lqr": LQR,
    "lqr-tv": LQRTimeVarying,
    "lqr-actuator": LQRActuator,
}


class ControllerLoadError(ValueError):
    """A controller that cannot be built as asked; `params` lists (parameter, why) when
    its parameters were the cause, one per wrong parameter."""

    def __init__(self, message: str, params: list[tuple[str, str]] = ()):
        super().__init__(message)
        self.params = list(params)


def _load_class(spec: str) -> type:
    target, _, cls_name = spec.rpartition(":")
    if target.endswith(".py") or "/" in target:
        path = Path(target)
        if not path.is_file():
            raise ControllerLoadError(f"controller {spec!r}: no file {path}")
        mod_spec = importlib.util.spec_from_file_location(f"pantocosim_user_{path.stem}", path)
        module = importlib.util.module_from_spec(mod_spec)
        try:
            mod_spec.loader.exec_module(module)
        except Exception as e:
            raise ControllerLoadError(f"controller {spec!r}: importing {path} failed: {e!r}") from e
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as e:
            raise ControllerLoadError(f"controller {spec!r}: cannot import {target}: {e}") from e
    cls = getattr(module, cls_name, None)
    if cls is None:
        classes = [n for n, v in vars(module).items() if inspect.isclass(v) and issubclass(v, Controller)
                   and not n.startswith("_") and v is not Controller]
        raise ControllerLoadError(f"controller {spec!r}: {target} has no {cls_name!r}"
                                  f"{_did_you_mean(cls_name, classes)}"
                                  + (f"; its controller classes: {', '.join(sorted(classes))}" if classes else ""))
    if not (inspect.isclass(cls) and issubclass(cls, Controller)):
        raise ControllerLoadError(f"controller {spec!r}: {cls_name!r} is not a controller class (a class with "
                                  "reset(welcome) and __call__(k, y) -> u); nothing of it was called")
    return cls


def controller_class(spec: str) -> type:
    """The class a registered name, 'file.py:Class' or 'pkg.mod:Class' names (not 'fmu:')."""
    if ":" in spec:
        return _load_class(spec)
    if spec in REGISTRY:
        return REGISTRY[spec]
    raise ControllerLoadError(f"unknown controller {spec!r}{_did_you_mean(spec, REGISTRY)}; registered: "
                              f"{', '.join(sorted(REGISTRY))}, "
                              "or give 'path/file.py:Class' / 'package.module:Class' / 'fmu:path/ctrl.fmu'")


def _did_you_mean(name: str, choices) -> str:
    """' (did you mean 'x'?)' for the nearest of `choices`, case aside ('SkyHook' -> 'Skyhook')."""
    by_lower = {c.lower(): c for c in choices}
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=1, cutoff=0.6)
    return f" (did you mean {by_lower[close[0]]!r}?)" if close else ""


def _bind(spec: str, cls: type, params: dict) -> None:
    """Every parameter by name and type against the class's signature (signature.py): only the
    wrong ones are named, each with what is allowed."""
    problems = parameter_problems(cls, params)
    if problems:
        raise ControllerLoadError(f"controller {spec!r}: " + "; ".join(why for _, why in problems), problems)


def check_controller(spec: str, params: dict | None = None) -> None:
    """Raise ControllerLoadError when `spec` with `params` could not be built; builds nothing
    (an FMU: its file, version, interface and parameters, from its model description)."""
    params = dict(params or {})
    if spec.startswith("fmu:"):
        _check_fmu(spec, params)
        return
    cls = controller_class(spec)
    _bind(spec, cls, params)
    if spec in REGISTRY:  # our own classes check their values when built, and build cheaply (they design at reset)
        _build(spec, cls, params)


def make_controller(spec: str, params: dict | None = None):
    """A controller instance from a registered name, 'fmu:path/ctrl.fmu' or 'file.py:Class' /
    'pkg.mod:Class'."""
    params = dict(params or {})
    if spec.startswith("fmu:"):
        return _make_fmu(spec, params)
    cls = controller_class(spec)
    _bind(spec, cls, params)
    ctl = _build(spec, cls, params)
    for method in ("reset", "__call__"):
        if not callable(getattr(ctl, method, None)):
            raise ControllerLoadError(f"controller {spec!r} has no {method}(); a controller needs "
                                      "reset(welcome) and __call__(k, y) -> u")
    return ctl


def _make_fmu(spec: str, params: dict):
    from controller_client.controllers.fmu import FMUController  # FMPy is an optional extra: imported only for an FMU
    try:
        return FMUController(spec.removeprefix("fmu:"), **params)
    except (ValueError, ImportError) as e:
        raise ControllerLoadError(f"controller {spec!r}: {e}") from None


def _check_fmu(spec: str, params: dict) -> None:
    """The FMU's file, FMI version, interface and parameters, from its model description (its
    binary is not loaded: that happens only where the controller runs)."""
    path = spec.removeprefix("fmu:")
    if not Path(path).is_file():
        raise ControllerLoadError(f"controller {spec!r}: no file {path}")
    try:
        from controller_client.fmu.binding import split_params, starts_for
        from controller_client.fmu.description import describe_fmu
        d = describe_fmu(path)
        starts_for(d.label, list(d.variables), split_params(params)[2])
    except (ValueError, ImportError) as e:
        raise ControllerLoadError(f"controller {spec!r}: {e}") from None


def fmu_notes(spec: str, model: dict, params: dict | None = None) -> list[str]:
    """What a run says about an FMU controller on this plant (inputs left at their start values,
    a step coarser than dt); [] for any other controller."""
    if not spec.startswith("fmu:"):
        return []
    from controller_client.fmu.fit import plant_check
    return plant_check(spec.removeprefix("fmu:"), dict(params or {}), model)[1]


def _build(spec: str, cls: type, params: dict):
    """cls(**params); a value the class refuses (ValueError, TypeError) is a bad parameter."""
    try:
        return cls(**params)
    except (ValueError, TypeError) as e:
        given = ", ".join(f"{k} = {v!r}" for k, v in params.items()) or "no parameters"
        raise ControllerLoadError(f"controller {spec!r} refused its parameters ({given}): {e}") from None


def plant_problems(spec: str, model: dict, params: dict | None = None) -> list[str]:
    """What the controller `spec` with `params` says it cannot control about the plant described
    by `model` (ChecksPlant; a class with the method is built for it), with the registered
    controllers that can ([]: fine, or a controller that does not say; an FMU: its binding, read
    from its model description)."""
    if spec.startswith("fmu:"):  # from its model description: its binary is not loaded here
        from controller_client.fmu.fit import plant_check
        return plant_check(spec.removeprefix("fmu:"), dict(params or {}), model)[0]
    if not callable(getattr(controller_class(spec), "plant_problems", None)):
        return []
    problems = list(make_controller(spec, params).plant_problems(model))
    if problems:
        fit = [n for n, c in sorted(REGISTRY.items()) if n != spec and not (
            callable(getattr(c, "plant_problems", None)) and c().plant_problems(model))]
        problems = [f"{p} (controllers for this plant: {', '.join(fit)})" for p in problems]
    return problems
