"""A controller that is an FMU (FMI 2.0 / 3.0 co-simulation): `fmu:path/to/ctrl.fmu`.

Per step k: the measurements go to the FMU's inputs, one communication step of the plant's
dt from t_k = t0 + k dt, and the outputs after it are the controls of step k (a controller FMU
computes them inside doStep from the inputs it was given, as a sampled controller does).
A step that is not the one after the last (a standby FMU made active, a reconnect) restarts
the FMU at that step's time, since an FMU cannot jump in time.
"""
from __future__ import annotations

from pathlib import Path

from protocol import errors as E

from controller_client.fmu.binding import BindingError, bind, check_step, split_params, starts_for
from controller_client.fmu.instance import FMUFailed, FMUInstance

PREFIX = "fmu:"


class FMUController:
    def __init__(self, path: str, **params):
        self.path = Path(path)
        if not self.path.is_file():
            raise BindingError(f"FMU {path}: no such file")
        self._inputs, self._outputs, start_values = split_params(params)
        self.fmu = FMUInstance(self.path)
        try:
            self._starts = starts_for(self.fmu.label, self.fmu.variables, start_values)
        except BindingError:
            self.fmu.close()
            raise
        self._last_k = None

    def reset(self, welcome) -> None:
        label = self.fmu.label
        try:
            check_step(label, welcome.dt, self.fmu.fixed_internal_step)
            self.binding = bind(label, self.fmu.variables, [m.name for m in welcome.measurements],
                                [c.name for c in welcome.controls], self._inputs, self._outputs)
        except BindingError as e:
            raise E.LocalProtocolError(str(e)) from None
        self._dt, self._t0 = welcome.dt, welcome.t0
        self._start(welcome.start_step)

    def _start(self, k: int) -> None:
        try:
            self.fmu.start(self._t0 + k * self._dt, self._starts)
        except FMUFailed as e:
            raise E.LocalProtocolError(str(e), step=k) from None
        self._last_k = k - 1

    def __call__(self, k: int, y) -> list[float]:
        if k != self._last_k + 1:
            self._start(k)
        b = self.binding
        try:
            u = self.fmu.step(k, self._t0 + k * self._dt, self._dt, b.input_vrs, [y[i] for i in b.input_index],
                              b.output_vrs)
        except FMUFailed as e:
            raise E.LocalProtocolError(str(e), step=k) from None
        self._last_k = k
        return list(u)

    def close(self) -> None:
        self.fmu.close()
