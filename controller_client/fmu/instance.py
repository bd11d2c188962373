"""One FMU instance through FMPy: extract, load, instantiate, set the start values, initialise
at a start time, step with inputs -> outputs, terminate and free.

FMI 2.0 and 3.0 co-simulation differ in names (setReal / setFloat64, setupExperiment folded
into enterInitializationMode) and in what doStep returns; this file is the only place that
knows. What the FMU is (and whether it can be run at all) is decided before anything is
extracted (description.py); whatever fails after the extraction removes it again.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from controller_client.fmu.binding import REAL_TYPES, Start
from controller_client.fmu.description import FMUDescription, FMURefused, describe_fmu, fmpy_modules

FMI2_ACCESSOR = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}  # FMI type -> set/get suffix


class FMUFailed(RuntimeError):
    """An FMI call that did not return OK; the message names the FMU, the call and the step."""


class FMUInstance:
    def __init__(self, path: str | Path | FMUDescription):
        fmpy, fmi2, fmi3 = fmpy_modules()
        d = path if isinstance(path, FMUDescription) else describe_fmu(path)
        self.description = d
        self.path, self.label, self.fmi3, self.model = d.path, d.label, d.fmi3, d.model
        self.variables = list(d.variables)
        self.fixed_internal_step, self.default_step = d.fixed_internal_step, d.default_step
        self._fmu = None
        self._live = False
        self._instantiated = False
        self._unzipped = fmpy.extract(str(self.path))
        try:
            cls = fmi3.FMU3Slave if self.fmi3 else fmi2.FMU2Slave
            self._fmu = cls(guid=d.model.guid, unzipDirectory=self._unzipped,
                            modelIdentifier=d.model.coSimulation.modelIdentifier, instanceName="pantocosim")
        except Exception as e:  # a library that does not load (missing symbol, wrong architecture, ...)
            self.close()
            raise FMURefused(f"FMU {self.label}: its binary does not load: {e}") from None

    def _accessor(self, kind: str, fmi_type: str):
        """FMPy's setX/getX for an FMI type (FMI 3.0 names them by type, FMI 2.0 by family)."""
        return getattr(self._fmu, kind + (fmi_type if self.fmi3 else FMI2_ACCESSOR[fmi_type]))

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
            self._do(f"setting {s.var.name} = {s.value!r}", self._accessor("set", s.var.type), [s.var.vr], [s.value])
        if self.fmi3:
            self._do("enterInitializationMode", f.enterInitializationMode, startTime=t)
            self._do("exitInitializationMode", f.exitInitializationMode)
        else:
            self._do("setupExperiment", f.setupExperiment, startTime=t)
            self._do("enterInitializationMode", f.enterInitializationMode)
            self._do("exitInitializationMode", f.exitInitializationMode)
        self._live = True

    def output_reader(self, out_vrs, out_types):
        """A function (where) -> the controls as doubles, one get call per FMI type: the
        conversions are exact (binding.EXACT_TO_DOUBLE), a Boolean gives 0.0 or 1.0."""
        real = "Float64" if self.fmi3 else "Real"
        types = tuple(out_types) or (real,) * len(out_vrs)
        if all(t in REAL_TYPES for t in types):  # the common case: one call, doubles as they are
            get, vrs = self._accessor("get", real), list(out_vrs)
            return lambda where: self._do(f"get{real}", get, vrs, where=where)
        groups = {}
        for i, (vr, t) in enumerate(zip(out_vrs, types)):
            groups.setdefault(t, ([], []))
            groups[t][0].append(vr)
            groups[t][1].append(i)
        plan = [(t, self._accessor("get", t), vrs, pos) for t, (vrs, pos) in groups.items()]

        def read(where):
            u = [0.0] * len(types)
            for t, get, vrs, pos in plan:
                for i, v in zip(pos, self._do(f"get {t}", get, vrs, where=where)):
                    u[i] = float(v)
            return u
        return read

    def step(self, k: int, t: float, dt: float, in_vrs, values, read_outputs) -> list[float]:
        """Inputs of step k, one communication step from t to t + dt, the outputs after it."""
        f = self._fmu
        where = f"at step {k} (t = {t:.9g} s, step {dt:g} s)"
        if self.fmi3:
            if in_vrs:
                self._do("setFloat64", f.setFloat64, in_vrs, values, where=where)
            _, terminate, _, _ = self._do("doStep", f.doStep, t, dt, where=where)
            if terminate:
                raise FMUFailed(f"FMU {self.label} asked to terminate the simulation {where}")
            return read_outputs(where)
        if in_vrs:
            self._do("setReal", f.setReal, in_vrs, values, where=where)
        self._do("doStep", f.doStep, t, dt, where=where)
        return read_outputs(where)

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
