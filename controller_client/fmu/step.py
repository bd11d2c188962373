"""The FMU's own step against the plant's dt (pure).

The communication step is always the plant's dt: doStep(t_k, dt) once per plant step. An FMI
3.0 FMU may declare `fixedInternalStepSize` h: it then advances in steps of h inside doStep.
Per FMI 3.0 the importer chooses the communication step, so either works:
- dt a whole multiple of h: n internal steps per plant step, nothing to say;
- h a whole multiple of dt (h coarser): the FMU's internal steps still land on communication
  points, but what it computes per internal step changes only every h/dt plant steps (a
  staircase at 1/h Hz; a direct feed-through computed on each get is not held): run, with a
  warning;
- neither: its internal steps fall between the plant's steps, which nothing can reach:
  refused, with a dt the scenario check accepts that would work.
FMI 2.0 declares no internal step: its default experiment's step size, when coarser than dt,
is only said (an FMU may step internally at that rate; nothing outside can tell).
"""
from __future__ import annotations

import math

from controller_client.fmu.binding import BindingError

# run.dt bounds of the scenario check (plant_server/config/scenario.py): advice stays inside them.
DT_MIN, DT_MAX = 1e-6, 0.01
_REL = 1e-9


def _whole(ratio: float) -> int | None:
    n = round(ratio)
    return n if n >= 1 and abs(ratio - n) <= _REL * max(1.0, ratio) else None


def step_notes(fmu: str, dt: float, fixed_internal: float | None, default_step: float | None = None) -> list[str]:
    """Warnings for an FMU whose step is coarser than dt ([] when it fits); BindingError
    when its fixed internal step cannot land on the plant's dt grid."""
    if fixed_internal is None:
        if default_step and default_step > dt * (1 + _REL):
            return [f"FMU {fmu}: its default experiment steps at {default_step:.12g} s, coarser than the plant's "
                    f"dt = {dt:g} s; FMI 2.0 does not say whether it steps internally at that rate (if it does, "
                    "its outputs change only that often)"]
        return []
    h = float(fixed_internal)
    if not (math.isfinite(h) and h > 0.0):
        raise BindingError(f"FMU {fmu}: its fixedInternalStepSize {fixed_internal!r} is no positive step")
    if _whole(dt / h) is not None:
        return []
    m = _whole(h / dt)
    if m is not None:
        return [f"FMU {fmu}: it steps internally at {h:.12g} s, coarser than the plant's dt = {dt:g} s: what it "
                f"computes per internal step changes only every {m} plant steps (a staircase at {1.0 / h:.6g} Hz, "
                "the FMU's own rate)"]
    raise BindingError(f"FMU {fmu}: it steps internally at {h:.12g} s, and the plant's dt = {dt:g} s is neither a "
                       f"whole multiple nor a whole fraction of that: its steps cannot land on the plant's step "
                       f"grid; set run.dt = {_advice(h, dt)} s (any dt for which dt / {h:.12g} or {h:.12g} / dt "
                       f"is a whole number, between {DT_MIN:g} and {DT_MAX:g} s)")


def _advice(h: float, dt: float) -> str:
    """The run.dt nearest to `dt` (not above it when one exists) that h lands on, within the
    scenario check's bounds: a whole multiple h*m or a whole fraction h/n of h."""
    candidates = [h * m for m in range(1, int(DT_MAX / h) + 1)] if h <= DT_MAX else []
    n = max(1, math.ceil(h / DT_MAX - _REL))
    while h / n >= DT_MIN and len(candidates) < 10_000:
        candidates.append(h / n)
        n += 1
    fine = [c for c in candidates if DT_MIN <= c <= DT_MAX * (1 + _REL)]
    below = [c for c in fine if c <= dt * (1 + _REL)]
    best = max(below) if below else min(fine, default=DT_MIN)
    return f"{best:.12g}"
