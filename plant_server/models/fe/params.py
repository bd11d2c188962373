"""Parameters of the dynamic finite-element catenary ("fe:<name>" catenaries).

One flat dict per catenary, SI units, built from the data files and checked:

- ``fe:en50318``: the EN 50318 reference model, data/en50318.toml [catenary] as it is
  (pre-sag there is in metres at mid-span);
- ``fe:SYT 15/15``, ``fe:SYT 7.0/9.8``: data/catenaries.toml through static.py's
  normalisation (so the droppers, steady arms, dropper and support stiffness are exactly
  those of the static model the lumped plant uses); pre-sag there is metres at mid-span
  or the design rule of models/presag.py. What that file does not give (bending stiffness, stitch-wire mass, damping,
  encumbrance) is representative, see REPRESENTATIVE.

FE settings (all numbers, so that a scenario's [plant.catenary_params] can carry them):
spans, element_size, damping_ratio, damping_f1_hz, damping_f2_hz, rayleigh_alpha,
rayleigh_beta, slack_droppers (1 = droppers carry no compression, 0 = linear bars).
Any wire parameter of the catenary's table can be overridden the same way.
"""

from __future__ import annotations

import math
import tomllib

from plant_server.data import CATENARIES_FILE, EN50318_FILE
from plant_server.models.catenary import merge_params
from plant_server.models.fe import static as fe_static
from plant_server.models.presag import DESIGN_FORCE

EN50318 = "en50318"

FE_SETTINGS = {
    "spans": 10.0,            # spans modelled (whole model = spans * span, wires anchored at both ends)
    "element_size": 0.5,      # m, target length of a wire element (docs/fe-validation.md: converged)
    "damping_f1_hz": 1.0,     # Rayleigh damping matched to damping_ratio at f1 and f2 (Hz)
    "damping_f2_hz": 20.0,
    "slack_droppers": 1.0,    # 1: a dropper in compression carries no force
}
# Not in catenaries.toml: chosen here, stated in docs/fe-validation.md.
# Bending stiffness scaled from the EN 50318 wires by (mass per length)^2 (same material,
# I ~ A^2 for a solid section); stitch wire Bz 35 mm2; encumbrance only names dropper lengths.
REPRESENTATIVE = {
    "damping_ratio": 0.005,   # as the EN 50318 reference model
    "stitch_mass": 0.31,      # kg/m
    "encumbrance": 1.2,       # m, messenger above the contact wire at the supports
    "zigzag_en50318": 0.3,    # m, the EN 50318 data gives none; only the 'stagger' output uses it
}
EN50318_CONTACT = (1.35, 195.0)     # kg/m, N m^2
EN50318_MESSENGER = (1.07, 131.7)

WIRE_KEYS = ("span", "contact_mass", "contact_tension", "contact_EI", "messenger_mass", "messenger_tension",
             "messenger_EI", "dropper_stiffness", "steady_arm_stiffness", "messenger_support_stiffness",
             "presag", "encumbrance", "stitch_length", "stitch_tension", "stitch_mass", "zigzag",
             "damping_ratio")

__all__ = ["fe_catenary_params", "known_fe_catenaries", "rayleigh_coefficients", "EN50318"]


def known_fe_catenaries() -> list[str]:
    return [EN50318, *fe_static.known_catenaries()]


def _en50318_table() -> dict:
    with open(EN50318_FILE, "rb") as fh:
        return tomllib.load(fh)


def _en50318(overrides: dict) -> dict:
    c = _en50318_table()["catenary"]
    p = {
        "name": EN50318, "spans": float(c["spans"]), "span": c["span"], "encumbrance": c["encumbrance"],
        "contact_mass": c["contact_mass"], "contact_tension": c["contact_tension"], "contact_EI": c["contact_EI"],
        "messenger_mass": c["messenger_mass"], "messenger_tension": c["messenger_tension"],
        "messenger_EI": c["messenger_EI"], "dropper_stiffness": c["dropper_stiffness"],
        "steady_arm_stiffness": c["steady_arm_stiffness"],
        "messenger_support_stiffness": c["messenger_support_stiffness"],
        "presag": c["presag"], "damping_ratio": c["damping_ratio"],
        "stitch_length": 0.0, "stitch_tension": 0.0, "stitch_mass": 0.0,
        "zigzag": REPRESENTATIVE["zigzag_en50318"], "source": str(EN50318_FILE.name),
    }
    p.update(overrides)
    p["dropper_positions"] = [float(d) for d in c["droppers"]]
    p["presag_m"] = float(p["presag"])
    p["presag_unit"] = "m at mid-span"
    return p


def _syt(name: str, overrides: dict) -> dict:
    table = fe_static.load_catenary_params(name)
    static_keys = {k: v for k, v in overrides.items() if k in table or k in fe_static.DEFAULTS
                   or k in ("steady_arm_stiffness", "presag", DESIGN_FORCE)}
    table, _ = fe_static.resolve_presag(merge_params(table, static_keys))
    for key in ("damping", "damping_factor"):  # the lumped model's catenary damper: the FE model has its own
        table.pop(key, None)
    q = fe_static.normalise_params(table)  # droppers, steady arm, dropper/support stiffness as static.py
    cm, mm = float(q["contact_mass"]), float(q.get("messenger_mass", 0.6))
    p = {
        "name": name, "spans": FE_SETTINGS["spans"], "span": q["span"],
        "contact_mass": cm, "contact_tension": q["contact_tension"],
        "contact_EI": EN50318_CONTACT[1] * (cm / EN50318_CONTACT[0]) ** 2,
        "messenger_mass": mm, "messenger_tension": q["messenger_tension"],
        "messenger_EI": EN50318_MESSENGER[1] * (mm / EN50318_MESSENGER[0]) ** 2,
        "dropper_stiffness": q["dropper_stiffness"], "steady_arm_stiffness": q["steady_arm_stiffness"],
        "messenger_support_stiffness": q["messenger_support_stiffness"],
        "presag": q["presag"], "stitch_length": q["stitch_length"], "stitch_tension": q["stitch_tension"],
        "stitch_mass": REPRESENTATIVE["stitch_mass"], "zigzag": q["zigzag"],
        "encumbrance": REPRESENTATIVE["encumbrance"], "damping_ratio": REPRESENTATIVE["damping_ratio"],
        "source": CATENARIES_FILE.name,
    }
    p.update({k: v for k, v in overrides.items() if k not in static_keys})
    p["dropper_positions"] = [float(d) for d in q["dropper_positions"]]
    p["presag_m"] = float(p["presag"])
    p["presag_unit"] = "m at mid-span"
    return p


def rayleigh_coefficients(zeta: float, f1: float, f2: float) -> tuple[float, float]:
    """(alpha, beta) of C = alpha M + beta K with damping ratio zeta at f1 and f2 [Hz]."""
    w1, w2 = 2.0 * math.pi * f1, 2.0 * math.pi * f2
    return 2.0 * zeta * w1 * w2 / (w1 + w2), 2.0 * zeta / (w1 + w2)


def fe_catenary_params(name: str, catenary_params: dict | None = None) -> dict:
    """The checked parameter dict of FE catenary ``name`` ('fe:' prefix optional)."""
    name = name.removeprefix("fe:")
    given = dict(catenary_params or {})
    allowed = {*FE_SETTINGS, "rayleigh_alpha", "rayleigh_beta", *WIRE_KEYS}
    if name in fe_static.known_catenaries():
        allowed.add(DESIGN_FORCE)  # the SYT catenaries' pre-sag from a design force (models/presag.py)
    unknown = sorted(set(given) - allowed)
    if unknown:
        raise ValueError(f"unknown FE catenary parameter(s) {', '.join(map(repr, unknown))}; "
                         f"allowed: {', '.join(sorted(allowed))}")
    for key, value in given.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise ValueError(f"FE catenary parameter {key!r} must be a number, got {value!r}")
    settings = {k: float(given.pop(k)) for k in FE_SETTINGS if k in given}
    rayleigh = {k: float(given.pop(k)) for k in ("rayleigh_alpha", "rayleigh_beta") if k in given}
    if name == EN50318:
        p = _en50318(given)
    elif name in fe_static.known_catenaries():
        p = _syt(name, given)
    else:
        raise ValueError(f"unknown FE catenary 'fe:{name}'; known: "
                         f"{', '.join('fe:' + n for n in known_fe_catenaries())}")
    p = {**FE_SETTINGS, **p, **settings}
    spans = p["spans"]
    if not (spans == int(spans) and 3 <= spans <= 100):
        raise ValueError(f"spans must be a whole number 3..100, got {spans}")
    p["spans"] = int(spans)
    p["slack_droppers"] = bool(p["slack_droppers"])
    positive = ("span", "contact_mass", "contact_tension", "messenger_mass", "messenger_tension",
                "dropper_stiffness", "element_size", "damping_f1_hz", "damping_f2_hz")
    bad = [k for k in positive if not (p[k] > 0.0 and math.isfinite(p[k]))]
    bad += [k for k in ("contact_EI", "messenger_EI", "steady_arm_stiffness", "stitch_mass", "damping_ratio",
                        "stitch_length", "stitch_tension") if not (p[k] >= 0.0 and math.isfinite(p[k]))]
    bad += [k for k in ("messenger_support_stiffness",) if not p[k] > 0.0]
    if not p["element_size"] <= 0.25 * p["span"]:
        bad.append("element_size (at most a quarter of the span)")
    if bad:
        raise ValueError(f"FE catenary fe:{name}: parameters out of range: {', '.join(sorted(set(bad)))}")
    if rayleigh:
        p["rayleigh_alpha"] = rayleigh.get("rayleigh_alpha", 0.0)
        p["rayleigh_beta"] = rayleigh.get("rayleigh_beta", 0.0)
        p["damping_source"] = "rayleigh_alpha/rayleigh_beta given"
    else:
        p["rayleigh_alpha"], p["rayleigh_beta"] = rayleigh_coefficients(
            p["damping_ratio"], p["damping_f1_hz"], p["damping_f2_hz"])
        p["damping_source"] = (f"damping_ratio {p['damping_ratio']:g} at {p['damping_f1_hz']:g} Hz "
                               f"and {p['damping_f2_hz']:g} Hz")
    return p
