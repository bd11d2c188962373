"""The pantograph as a chain of bodies, roof -> ... -> head, with everything the
right-hand side needs precomputed (one formulation for 2-mass, 2-mass + roll, 3-mass).

Generalised coordinates q, measured from the static equilibrium reference:
    [z_<body> for bodies roof -> head] + [roll if the head rolls] + [z_cat if modal]
and the state is q followed by dq/dt (names vz_<body>, roll_rate, vz_cat). An actuator
with dynamics of its own (the air spring, thesis ch. 9, models/actuator.py) appends its
states after these: [act_valve, act_force, act_force_rate] (N, N, N/s; deviations from
the preload).

Reference (q = 0): the static equilibrium on the mean catenary stiffness, unloaded wire
at w = 0, no stagger, control 0, constant forces at the reference speed. The frame-to-roof
spring is neutral there: the preload is the air-spring force at that working height, so
every internal spring carries exactly the static load it needs and the static contact
force is F0 = preload + aero uplift, whatever k_roof is. The wire's unloaded height in
our coordinates is then w(x) - F0 / k_series(k_mean) (the static penetration).

The modal catenary mass (3-mass) is reached through the link: the contact element
(k_contact parallel c_contact) in series with the wire's local element (k_wire parallel
the catenary damper c_cat, the waves the wire carries away from the contact point), folded
to first order like the 2-mass contact (series, series_damping). m_c hangs on the rest of
the catenary's stiffness, k_g(x) = k k_w / (k_w - k), so that the static stiffness the head
meets is k(x) in series with k_contact, as in the 2-mass model (modal_spring). Without
k_wire (infinite: the analytic catenary) the link is the contact element alone. The state
z_cat is the modal mass's deflection; the wire's unloaded profile w(x) belongs to the
contact's kinematics (the gap is z_head - w(x) - z_cat, as the 2-mass penetration is
z_head - w(x)), so its kinks at the droppers reach the head through the local link, not
through the modal mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from plant_server.models.actuator import STATE_NAMES as ACT_STATE_NAMES
from plant_server.models.actuator import AirSpring, make_air_spring
from plant_server.models.actuator import ACTUATOR_PARAMS
from plant_server.models.bandwidth import BANDWIDTH_PARAMS
from plant_server.models.aero import AeroUplift, make_aero
from plant_server.models.pantograph.params import PantographParams

ACTUATORS = ("none", "frame", "head", "air-spring")  # 'air-spring' appends actuator states

__all__ = ["Chain", "assemble_chain", "stop_force", "series", "series_damping", "modal_spring", "ACTUATORS"]


def series(k_a: float, k_b: float) -> float:
    if math.isinf(k_a):
        return k_b
    if math.isinf(k_b):
        return k_a
    return k_a * k_b / (k_a + k_b)


def modal_spring(k: float, k_wire: float) -> float:
    """The spring the modal mass hangs on, k_g = k k_w / (k_w - k): in series with the wire's
    local stiffness k_w it gives the catenary's static stiffness k (k_w infinite: k itself)."""
    return k if math.isinf(k_wire) else k * k_wire / (k_wire - k)


def series_damping(k_cat: float, k_contact: float, c_cat: float, c_contact: float) -> float:
    """The damper of the catenary element (k_cat parallel c_cat) in series with the contact
    element (k_contact parallel c_contact), to first order in frequency:
    (k_c^2 c_cat + k_cat^2 c_c) / (k_cat + k_c)^2, so that the massless wire point between
    the two needs no state of its own. In the thesis's element (one spring-damper from the
    head to the wire: k_c -> infinity) this is exact at every frequency; the 50 kN/m
    penalty spring adds its compliance, and the first-order element then differs from the
    exact series by about |k_cat + i w c_cat| / k_c (2 % at 1 Hz, 12 % at 5 Hz for the
    SYT 7.0/9.8 default damper: |k_cat + i w c_cat| / k_c evaluated there)."""
    if math.isinf(k_cat):
        return c_contact
    d = k_cat + k_contact
    return (k_contact * k_contact * c_cat + k_cat * k_cat * c_contact) / (d * d)


def stop_force(rel: float, ks: float, ds: float) -> float:
    """Force on the head from a stroke stop: zero inside +-ds, ks * excess beyond."""
    if rel > ds:
        return -ks * (rel - ds)
    if rel < -ds:
        return -ks * (rel + ds)
    return 0.0


@dataclass(frozen=True, slots=True)
class Chain:
    body_names: tuple[str, ...]  # roof -> head
    masses: tuple[float, ...]
    inv_masses: tuple[float, ...]
    stiffness: tuple[float, ...]  # link i: body i to body i-1 (the roof for i = 0)
    damping: tuple[float, ...]
    head_roll: bool
    j_roll: float
    k_roll: float  # k_head b^2: two units k/2 at +-b
    c_roll: float
    b: float  # half-distance of the two head suspension units (each carries a stop of ks/2)
    ks: float  # total stop stiffness (both units)
    ds: float  # free stroke of each unit
    k_contact: float
    modal: bool
    m_c: float
    c_c: float
    c_contact: float  # damper of the contact element (parallel to k_contact)
    c_cat: float  # catenary damper parallel to k(x) (2-mass: in series with the contact)
    k_mean: float
    f_static: float  # F0, contact force at the reference
    pen_ref: float  # contact penetration at the reference
    cat_ref: float  # modal: catenary spring deflection at the reference, F0 / k_mean
    preload: float
    aero: AeroUplift
    aero_body: int  # index into body_names
    aero_ref: float  # aero force at the reference speed
    actuator: str
    act_body: int  # index into body_names, -1 = no actuator
    n_bodies: int
    n_q: int
    i_roll: int  # index in q, -1 = none
    i_cat: int  # index in q, -1 = none
    state_names: tuple[str, ...]  # the whole integrated state, actuator states last
    air: AirSpring | None = None  # actuator 'air-spring': its dynamics and limits
    n_act: int = 0  # actuator states after the 2 n_q mechanical ones
    k_wire: float = math.inf  # the wire's local stiffness (modal: in the head-to-m_c link)
    k_link: float = 0.0  # modal: head to m_c, series(k_contact, k_wire)
    c_link: float = 0.0  # modal: its damper, series_damping(k_wire, k_contact, c_cat, c_contact)

    @property
    def n_states(self) -> int:
        return 2 * self.n_q + self.n_act

    @property
    def n_plant_states(self) -> int:
        return 2 * self.n_q

    @property
    def k_series_mean(self) -> float:
        return series(self.k_mean, self.k_contact)

    @property
    def c_series_mean(self) -> float:
        """The contact's damper at the mean catenary stiffness (2-mass; see series_damping)."""
        return series_damping(self.k_mean, self.k_contact, self.c_cat, self.c_contact)

    def with_modal(self, m_c: float, c_c: float) -> "Chain":
        return replace(self, m_c=float(m_c), c_c=float(c_c))


def assemble_chain(params: PantographParams, *, actuator: str, k_mean: float, c_cat: float = 0.0,
                   direction: str = "closed", v_ref: float = 0.0, actuator_params: dict | None = None,
                   k_wire: float = math.inf) -> Chain:
    """The chain for a parameter set, actuator, mean catenary stiffness, catenary damper [N s/m],
    reference speed [m/s] and the wire's local stiffness [N/m] (modal only), with the modal
    catenary mass as the parameters give it (build.build_chain chooses a missing one). The air
    spring acts on the lowest body (the frame) and takes `actuator_params`."""
    if actuator not in ACTUATORS:
        raise ValueError(f"unknown actuator {actuator!r}; allowed: {', '.join(ACTUATORS)}")
    if params.preload is None:
        raise ValueError(f"pantograph {params.name!r}: no preload chosen (choices {params.preload_choices})")
    air = None
    if actuator == "air-spring":
        air = make_air_spring(actuator_params, preload=params.preload, air_spring_range=params.air_spring_range)
    elif actuator_params and (actuator not in ("frame", "head") or set(actuator_params) - set(BANDWIDTH_PARAMS)):
        raise ValueError(f"plant.actuator_params {sorted(actuator_params)}: actuator 'air-spring' takes "
                         f"{', '.join(ACTUATOR_PARAMS)}; 'frame' and 'head' take {', '.join(BANDWIDTH_PARAMS)} "
                         f"(their declared bandwidth, the plant applies it); not for {actuator!r}")
    if not k_mean > 0.0:
        raise ValueError(f"mean catenary stiffness must be positive, got {k_mean}")
    if not c_cat >= 0.0:
        raise ValueError(f"catenary damping must be >= 0 N s/m, got {c_cat}")
    names = params.body_names
    n = len(names)
    aero = make_aero(params.aero_kind, direction, params.aero_coeffs)
    aero_ref = aero(v_ref)
    f_static = params.preload + aero_ref
    q_names = [f"z_{b}" for b in names]
    i_roll = i_cat = -1
    if params.head_roll:
        i_roll = len(q_names)
        q_names.append("roll")
    if params.modal:
        i_cat = len(q_names)
        q_names.append("z_cat")
    rates = [("vz_" + q[2:]) if q.startswith("z_") else "roll_rate" for q in q_names]
    kc = params.contact_stiffness
    if not k_wire > k_mean:
        raise ValueError(f"the wire's local stiffness {k_wire} N/m must exceed the mean catenary stiffness {k_mean}")
    k_link = series(kc, k_wire)
    c_link = series_damping(k_wire, kc, float(c_cat), params.contact_damping)
    k_head, c_head, b2 = params.stiffness[-1], params.damping[-1], params.b * params.b
    chain = Chain(
        body_names=names, masses=params.masses, inv_masses=tuple(1.0 / m for m in params.masses),
        stiffness=params.stiffness, damping=params.damping, head_roll=params.head_roll,
        j_roll=params.j1, k_roll=k_head * b2, c_roll=c_head * b2, b=params.b, ks=params.ks, ds=params.ds,
        k_contact=kc, modal=params.modal, m_c=params.m_c or 0.0, c_c=params.c_c or 0.0,
        c_contact=params.contact_damping, c_cat=float(c_cat), k_mean=float(k_mean), f_static=f_static,
        pen_ref=f_static / (k_link if params.modal else series(k_mean, kc)),
        cat_ref=f_static / modal_spring(k_mean, k_wire), preload=params.preload, aero=aero,
        aero_body=names.index(params.aero_body) if params.aero_kind != "none" else n - 1,
        aero_ref=aero_ref, actuator=actuator,
        act_body={"none": -1, "frame": 0, "head": n - 1, "air-spring": 0}[actuator],
        n_bodies=n, n_q=len(q_names), i_roll=i_roll, i_cat=i_cat,
        state_names=tuple(q_names + rates + (list(ACT_STATE_NAMES) if air else [])),
        air=air, n_act=len(ACT_STATE_NAMES) if air else 0,
        k_wire=float(k_wire), k_link=k_link, c_link=c_link,
    )
    return chain
