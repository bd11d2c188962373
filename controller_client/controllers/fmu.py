"""A controller that is an FMU (FMI 2.0 / 3.0 co-simulation): `fmu:path/to/ctrl.fmu`.

Per step k: the measurements go to the FMU's inputs, one communication step of the plant's
dt from t_k = t0 + k dt, and the outputs after it are the controls of step k (a controller FMU
computes them inside doStep from the inputs it was given, as a sampled controller does).
A step that is not the one after the last (a standby FMU made active, a reconnect) restarts
the FMU at that step's time, since an FMU cannot jump in time.

Everything that can be decided from the model description (FMI version, interface, start
values, binding, step) is decided before the binary is loaded: at construction (version,
interface, parameters) and in plant_problems (the rest, on WELCOME's model), so that a
refusal is one clear message and leaves nothing extracted.
"""
from __future__ import annotations

from protocol import errors as E

from controller_client.fmu.binding import BindingError, split_params, starts_for
from controller_client.fmu.description import describe_fmu
from controller_client.fmu.fit import fit
from controller_client.fmu.instance import FMUFailed, FMUInstance

PREFIX = "fmu:"


class FMUController:
    def __init__(self, path: str, **params):
        self.description = describe_fmu(path)        # refuses what cannot run, before any extraction
        self._params = dict(params)
        _, _, start_values = split_params(params)
        starts_for(self.description.label, list(self.description.variables), start_values)
        self.fmu = FMUInstance(self.description)
        self._last_k = None
        self.notes: tuple[str, ...] = ()

    def plant_problems(self, model: dict) -> list[str]:
        """Client.Session asks this on WELCOME, before reset: the binding's refusals."""
        try:
            self._fit_to(model.get("measurements", []), model.get("controls", []), model.get("dt"))
        except BindingError as e:
            return [str(e)]
        return []

    def _fit_to(self, measurements, controls, dt) -> None:
        names = [m[0] if isinstance(m, (list, tuple)) else getattr(m, "name", m) for m in measurements]
        ctl = [c[0] if isinstance(c, (list, tuple)) else getattr(c, "name", c) for c in controls]
        self._fit = fit(self.description, self._params, names, ctl, float(dt))

    def reset(self, welcome) -> None:
        try:
            self._fit_to(welcome.measurements, welcome.controls, welcome.dt)
        except BindingError as e:
            raise E.LocalProtocolError(str(e)) from None
        self.notes = self._fit.notes  # controller-client prints them; a plant-side run has them from its check
        b = self._fit.binding
        self._read = self.fmu.output_reader(b.output_vrs, b.output_types)
        self._dt, self._t0 = welcome.dt, welcome.t0
        self._start(welcome.start_step)

    def _start(self, k: int) -> None:
        try:
            self.fmu.start(self._t0 + k * self._dt, list(self._fit.starts))
        except FMUFailed as e:
            raise E.LocalProtocolError(str(e), step=k) from None
        self._last_k = k - 1

    def __call__(self, k: int, y) -> list[float]:
        if k != self._last_k + 1:
            self._start(k)
        b = self._fit.binding
        try:
            u = self.fmu.step(k, self._t0 + k * self._dt, self._dt, b.input_vrs, [y[i] for i in b.input_index],
                              self._read)
        except FMUFailed as e:
            raise E.LocalProtocolError(str(e), step=k) from None
        self._last_k = k
        return list(u)

    def close(self) -> None:
        self.fmu.close()
