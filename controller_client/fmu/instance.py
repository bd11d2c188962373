"""One FMU instance through FMPy: read the model description, extract, instantiate, set the
start values, initialise at a start time, step with inputs -> outputs, terminate and free.

FMI 2.0 and 3.0 co-simulation differ in names (setReal / setFloat64, setupExperiment folded
into enterInitializationMode) and in what doStep returns; this file is the only place that knows.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from controller_client.fmu.binding import Start, Variable

SETTERS = {  # FMI type -> (FMI 2.0 setter, FMI 3.0 setter)
    "Real": "setReal", "Float64": "setFloat64", "Integer": "setInteger", "Int32": "setInt32",
    "Boolean": "setBoolean",
}


class FMUFailed(RuntimeError):
    """An FMI call that did not return OK; the message names the FMU, the call and the step."""


def _fmpy():
    try:
        import fmpy
        from fmpy import fmi2, fmi3
    except ImportError:
        raise ImportError("FMU controllers need FMPy: pip install 'pantocosim[fmi]'") from None
    return fmpy, fmi2, fmi3


class FMUInstance:
    def __init__(self, path: str | Path):
        fmpy, fmi2, fmi3 = _fmpy()
        self.path = Path(path)
        self.label = self.path.name
        try:
            md = fmpy.read_model_description(str(self.path))
        except Exception as e:  # a zip that is no FMU, a broken modelDescription.xml, ...
            raise ValueError(f"FMU {self.path}: cannot read its model description: {e}") from None
        if md.coSimulation is None:
            raise ValueError(f"FMU {self.label} has no co-simulation interface (model exchange only); "
                             "export it for co-simulation")
        self.fmi3 = md.fmiVersion.startswith("3")
        self.model = md
        self.variables = [Variable(v.name, v.causality, v.type, v.valueReference) for v in md.modelVariables]
        self.fixed_internal_step = getattr(md.coSimulation, "fixedInternalStepSize", None)
        self.default_step = md.defaultExperiment.stepSize if md.defaultExperiment else None
        self._unzipped = fmpy.extract(str(self.path))
        cls = fmi3.FMU3Slave if self.fmi3 else fmi2.FMU2Slave
        self._fmu = cls(guid=md.guid, unzipDirectory=self._unzipped,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="pantocosim")
        self._live = False
        self._instantiated = False

    # --- life cycle ------------------------------------------------------------------------
    def start(self, t: float, starts: list[Start]) -> None:
        """Instantiate (once), set the start values, initialise at time t."""
        f = self._fmu
        if not self._instantiated:
            self._do("instantiate", f.instantiate)
            self._instantiated = True
        elif self._live:
            self._do("reset", f.reset)
        for s in starts:
            setter = getattr(f, SETTERS[s.var.type])
            self._do(f"setting {s.var.name} = {s.value!r}", setter, [s.var.vr], [s.value])
        if self.fmi3:
            self._do("enterInitializationMode", f.enterInitializationMode, startTime=t)
            self._do("exitInitializationMode", f.exitInitializationMode)
        else:
            self._do("setupExperiment", f.setupExperiment, startTime=t)
            self._do("enterInitializationMode", f.enterInitializationMode)
            self._do("exitInitializationMode", f.exitInitializationMode)
        self._live = True

    def step(self, k: int, t: float, dt: float, in_vrs, values, out_vrs) -> list[float]:
        """Inputs of step k, one communication step from t to t + dt, the outputs after it."""
        f = self._fmu
        where = f"at step {k} (t = {t:.9g} s, step {dt:g} s)"
        if self.fmi3:
            self._do("setFloat64", f.setFloat64, in_vrs, values, where=where)
            _, terminate, _, _ = self._do("doStep", f.doStep, t, dt, where=where)
            if terminate:
                raise FMUFailed(f"FMU {self.label} asked to terminate the simulation {where}")
            return self._do("getFloat64", f.getFloat64, out_vrs, where=where)
        self._do("setReal", f.setReal, in_vrs, values, where=where)
        self._do("doStep", f.doStep, t, dt, where=where)
        return self._do("getReal", f.getReal, out_vrs, where=where)

    def close(self) -> None:
        """terminate + freeInstance (best effort: the run is over) and remove the extraction."""
        f, self._fmu = self._fmu, None
        if f is not None and self._instantiated:
            for call in ((f.terminate, f.freeInstance) if self._live else (f.freeInstance,)):
                try:
                    call()
                except Exception:
                    pass
        if self._unzipped:
            shutil.rmtree(self._unzipped, ignore_errors=True)
            self._unzipped = None

    def _do(self, what: str, call, *args, where: str = "while starting", **kw):
        try:
            return call(*args, **kw)
        except Exception as e:
            hint = ""
            if what == "doStep" and self.default_step and abs(self.default_step - args[1]) > 1e-12:
                hint = f"; its default experiment steps at {self.default_step:g} s"
            raise FMUFailed(f"FMU {self.label}: {what} failed {where}: {e}{hint}") from e
