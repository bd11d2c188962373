"""The chain of a parameter set: chain.assemble_chain, then, for a modal catenary mass the
parameters leave open, the mass and damper that put the lowest eigenfrequency of the linear
model on the target (modal.choose_modal_mass). Kept apart from chain.py because choosing the
mass needs the linear model of the chain (linearize.py), which itself needs the Chain."""
from __future__ import annotations

import math

from plant_server.models.pantograph.chain import Chain, assemble_chain
from plant_server.models.pantograph.params import PantographParams

__all__ = ["build_chain"]


def build_chain(params: PantographParams, *, actuator: str, k_mean: float, c_cat: float = 0.0,
                direction: str = "closed", v_ref: float = 0.0, actuator_params: dict | None = None,
                mode_hz: float | None = None, k_wire: float = math.inf) -> Chain:
    """The chain for a parameter set, actuator, mean catenary stiffness, catenary damper
    [N s/m] and reference speed [m/s]. The air spring acts on the lowest body (the frame)
    and takes `actuator_params`. `k_wire`: the wire's local stiffness (chain.py; modal only). A modal catenary mass is placed on params.catenary_mode_hz,
    else on `mode_hz` (the catenary's lowest mode, modal.modal_target)."""
    chain = assemble_chain(params, actuator=actuator, k_mean=k_mean, c_cat=c_cat, direction=direction,
                           v_ref=v_ref, actuator_params=actuator_params, k_wire=k_wire)
    if params.modal and (params.m_c is None or params.c_c is None):
        # imported here: modal.py pulls in scipy.optimize, which a run without a modal mass never needs
        from plant_server.models.pantograph.modal import choose_modal_mass

        target = params.catenary_mode_hz if params.catenary_mode_hz is not None else mode_hz
        if target is None and params.m_c is None:
            raise ValueError(f"pantograph {params.name!r}: a modal catenary mass needs a target "
                             "(catenary_mode_hz) or m_c")
        m_c, c_c = choose_modal_mass(chain, target, m_c=params.m_c, c_c=params.c_c)
        chain = chain.with_modal(m_c, c_c)
    return chain
