"""Pantograph parameter sets: load by name or from a TOML file, apply overrides.

A set is read from data/pantographs.toml (or a file of the same shape) into one frozen
`PantographParams`. The shape: a 2-mass set gives m1, k1, c1, m2, k2, c2 (and j1, b, l for
a rolling head); a chain gives lists m, k, c from the head down; optional are ks, ds,
preload or static_uplift, contact_stiffness, aero (formula or kind) and aero_body.

A calibrated set may carry a [catenary] table of catenary rules fitted with it
(CATENARY_RULES: damping_factor, presag_design_force, damping, presag): they apply to
the named (FE-tabulated) catenaries unless the scenario's [plant.catenary_params] says
otherwise.

Every number has a flat override name, numbered from the head down as in the thesis
(m1 = head, m2 = frame / upper frame, m3 = lower frame; k_i, c_i is the link below body i,
so k1 is the head suspension and the last k is the link to the roof).

    >>> p = load_params("thesis-2mass", {"k1": 4500.0})
    >>> p.body_names, p.masses        # roof -> head: ('frame', 'head'), (15.0, 7.2)
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping

from plant_server.data import PANTOGRAPHS_FILE


# Body names from the roof up, by number of bodies in the chain.
BODY_NAMES = {1: ("head",), 2: ("frame", "head"), 3: ("lower", "upper", "head")}
# The thesis 3-mass model (ch. 8) is the thesis 2-mass pantograph plus a modal catenary mass.
# Its target, catenary_mode_hz, is the catenary's own lowest mode unless given (modal.py).
DERIVED_SETS = {"thesis-3mass": "thesis-2mass"}
MODAL_OPTIONAL = ("catenary_mode_hz", "m_c", "c_c")
# No stop unless a set gives one (ks = 0 switches it off).
STOP_DEFAULTS = {"ks": 0.0, "ds": 0.04}
CONTACT_STIFFNESS = 50000.0
# The thesis joins head and wire through a spring-damper (2.3). Its damper, parallel to the
# contact spring (representative: the order of the head suspension's own damper).
CONTACT_DAMPING = 10.0
AERO_KINDS = ("none", "thesis-table", "polynomial")
CATENARY_RULES = ("damping_factor", "presag_design_force", "damping", "presag")

__all__ = ["PantographParams", "load_params", "parameter_names", "known_sets", "parse_polynomial"]


@dataclass(frozen=True)
class PantographParams:
    """One pantograph parameter set, SI units. Tuples run from the roof up to the head."""

    name: str
    description: str
    status: str
    body_names: tuple[str, ...]
    masses: tuple[float, ...]
    stiffness: tuple[float, ...]  # link i joins body i to the body below (roof for i = 0)
    damping: tuple[float, ...]
    head_roll: bool  # head with roll: suspension as two units k/2, c/2 at +-b
    j1: float
    b: float
    l: float  # strip semi-length (informative: |stagger| should stay below it)
    ks: float  # head-stroke stop stiffness; 0 = no stop
    ds: float  # free head stroke each way from the static relative position
    preload: float | None  # static uplift on the lowest body; None = choose from preload_choices
    preload_choices: tuple[float, ...]
    contact_stiffness: float
    aero_kind: str  # none | thesis-table | polynomial
    aero_coeffs: tuple[float, ...]  # polynomial in v [km/h], lowest power first
    aero_formula: str
    aero_body: str
    air_spring_range: tuple[float, float] | None
    modal: bool  # thesis ch. 8 modal catenary mass between head and ground
    catenary_mode_hz: float | None  # None = the catenary's lowest mode (modal.modal_target)
    m_c: float | None  # None = chosen so the lowest eigenfrequency is catenary_mode_hz
    c_c: float | None  # None = chosen to keep the damping ratio of the lowest mode
    contact_damping: float
    values: tuple[tuple[str, float], ...]  # the flat, overridable numbers (for describe())
    catenary_rules: tuple[tuple[str, float], ...] = ()  # fitted with the set (see CATENARY_RULES)

    @property
    def n_bodies(self) -> int:
        return len(self.masses)

    def with_preload(self, preload: float) -> "PantographParams":
        values = dict(self.values)
        values["preload"] = float(preload)
        return replace(self, preload=float(preload), values=tuple(values.items()))

    def as_dict(self) -> dict:
        """Plain data (msgpack/JSON-able)."""
        return {
            "name": self.name, "description": self.description, "status": self.status,
            "bodies": list(self.body_names), "head_roll": self.head_roll,
            "aero": {"kind": self.aero_kind, "formula": self.aero_formula, "body": self.aero_body},
            "modal_catenary_mass": self.modal,
            "values": {k: float(v) for k, v in self.values},
            "catenary_rules": {k: float(v) for k, v in self.catenary_rules},
        }


def known_sets() -> list[str]:
    return sorted([*_read_toml(PANTOGRAPHS_FILE), *DERIVED_SETS])


def parameter_names(name_or_path: str | Path) -> tuple[str, ...]:
    """The parameters of a set that [plant.overrides] may give (ValueError: no such set)."""
    name, table, modal = _find_table(str(name_or_path))
    flat, fixed = _flatten(name, table, modal)
    return tuple(sorted({*flat, *fixed["optional"], "static_uplift"}))


def load_params(name_or_path: str | Path, overrides: Mapping[str, float] | None = None) -> PantographParams:
    """A parameter set by name (data/pantographs.toml) or from a TOML file path.

    A file holds either one set at its top level, or tables of sets: one table is taken
    as is, several need 'file.toml#set-name'.
    """
    name, table, modal = _find_table(str(name_or_path))
    flat, fixed = _flatten(name, table, modal)
    allowed_keys = {*flat, *fixed["optional"]}
    for key, value in (overrides or {}).items():
        key = "preload" if key == "static_uplift" else key
        if key not in allowed_keys:
            allowed = sorted({*allowed_keys, "static_uplift"})
            raise ValueError(
                f"unknown parameter {key!r} for pantograph {name!r}; allowed: {', '.join(allowed)}"
            )
        try:
            flat[key] = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {key!r} must be a number, got {value!r}") from None
    return _build(name, flat, fixed)


# -- reading -----------------------------------------------------------------------------

def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ValueError(f"pantograph file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"pantograph file {path} is not valid TOML: {exc}") from None


def _is_set(table: dict) -> bool:
    return "m" in table or ("m1" in table and "m2" in table)


def _find_table(spec: str) -> tuple[str, dict, bool]:
    builtin = _read_toml(PANTOGRAPHS_FILE)
    if spec in builtin:
        return spec, builtin[spec], False
    if spec in DERIVED_SETS:
        return spec, builtin[DERIVED_SETS[spec]], True
    path_part, _, set_name = spec.partition("#")
    path = Path(path_part)
    if path.suffix != ".toml" and not path.exists():
        raise ValueError(
            f"unknown pantograph {spec!r}; known sets: {', '.join(known_sets())}, "
            "or a path to a .toml file of the same shape"
        )
    data = _read_toml(path)
    if _is_set(data) and not set_name:
        return path.stem, data, False
    sets = {k: v for k, v in data.items() if isinstance(v, dict) and _is_set(v)}
    if set_name:
        if set_name not in sets:
            raise ValueError(f"no set {set_name!r} in {path}; sets there: {', '.join(sorted(sets)) or 'none'}")
        return set_name, sets[set_name], False
    if len(sets) != 1:
        raise ValueError(
            f"{path} holds {len(sets)} pantograph sets ({', '.join(sorted(sets))}); "
            f"choose one with '{path}#NAME'"
        )
    (only,) = sets
    return only, sets[only], False


def _number(name: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"pantograph {name!r}: {key} must be a number, got {value!r}")
    return float(value)


def _flatten(name: str, t: dict, modal: bool) -> tuple[dict, dict]:
    """(overridable numbers by flat name, the non-numeric rest)."""
    flat: dict[str, float] = {}
    if "m" in t:  # lists from the head down
        m, k, c = t["m"], t.get("k"), t.get("c")
        if not all(isinstance(v, list) for v in (m, k, c)) or not (len(m) == len(k) == len(c)) \
                or len(m) not in BODY_NAMES:
            raise ValueError(f"pantograph {name!r}: m, k, c must be lists of equal length 1..3")
        for i, (mi, ki, ci) in enumerate(zip(m, k, c), start=1):
            flat[f"m{i}"], flat[f"k{i}"], flat[f"c{i}"] = (_number(name, f"m{i}", mi),
                                                          _number(name, f"k{i}", ki), _number(name, f"c{i}", ci))
        n = len(m)
    else:
        for key in ("m1", "k1", "c1", "m2", "k2", "c2"):
            if key not in t:
                raise ValueError(f"pantograph {name!r}: missing {key}")
            flat[key] = _number(name, key, t[key])
        n = 2
    roll = "j1" in t
    if roll:
        for key in ("j1", "b", "l"):
            flat[key] = _number(name, key, t.get(key, 0.6 if key == "l" else float("nan")))
    for key, default in STOP_DEFAULTS.items():
        flat[key] = _number(name, key, t.get(key, default))
    flat["contact_stiffness"] = _number(name, "contact_stiffness", t.get("contact_stiffness", CONTACT_STIFFNESS))
    flat["contact_damping"] = _number(name, "contact_damping", t.get("contact_damping", CONTACT_DAMPING))
    preload = t.get("preload", t.get("static_uplift"))
    choices: tuple[float, ...] = ()
    if isinstance(preload, list):
        choices = tuple(_number(name, "preload", p) for p in preload)
    elif preload is not None:
        flat["preload"] = _number(name, "preload", preload)
    # aero: explicit 'aero' (formula or kind) wins; the thesis structure (roll head) takes the
    # thesis table on the head; otherwise none. A formula acts on the upper frame if any.
    aero = t.get("aero", "thesis-table" if roll else "none")
    formula_body = "upper" if n == 3 else "head"
    fixed = {
        "description": str(t.get("description", "")), "status": str(t.get("status", "user")),
        "n": n, "roll": roll, "modal": modal, "preload_choices": choices,
        # overridable though absent by default (auto-chosen or chosen per catenary)
        "optional": (MODAL_OPTIONAL if modal else ()) + (("preload",) if "preload" not in flat else ()),
        "aero": str(aero),
        "aero_body": str(t.get("aero_body", formula_body if aero not in ("none", "thesis-table") else "head")),
        "air_spring_range": tuple(t["air_spring_range"]) if "air_spring_range" in t else None,
        "catenary_rules": _catenary_rules(name, t.get("catenary", {})),
    }
    return flat, fixed


def _catenary_rules(name: str, table) -> tuple[tuple[str, float], ...]:
    if not isinstance(table, dict):
        raise ValueError(f"pantograph {name!r}: catenary must be a table of {', '.join(CATENARY_RULES)}")
    unknown = sorted(set(table) - set(CATENARY_RULES))
    if unknown:
        raise ValueError(f"pantograph {name!r}: catenary.{unknown[0]} is not a catenary rule; "
                         f"allowed: {', '.join(CATENARY_RULES)}")
    return tuple((k, _number(name, f"catenary.{k}", v)) for k, v in table.items())


# -- building ----------------------------------------------------------------------------

def _build(name: str, flat: dict, fixed: dict) -> PantographParams:
    n = fixed["n"]
    bad = [key for key, v in flat.items() if not math.isfinite(v)]
    bad += [f"m{i}" for i in range(1, n + 1) if not flat[f"m{i}"] > 0.0]
    bad += [key for key in flat if key[0] in "kc" and flat[key] < 0.0]
    bad += [key for key in ("ds", "contact_damping") if key in flat and flat[key] < 0.0]
    bad += [key for key in ("j1", "b") if key in flat and not flat[key] > 0.0]
    bad += [key for key in ("contact_stiffness", "catenary_mode_hz", "m_c") if key in flat and not flat[key] > 0.0]
    if bad:
        raise ValueError(f"pantograph {name!r}: parameters out of range: {', '.join(sorted(set(bad)))}")
    kind, coeffs, formula = fixed["aero"], (), ""
    if kind not in ("none", "thesis-table"):
        kind, coeffs, formula = "polynomial", parse_polynomial(fixed["aero"]), fixed["aero"]
    names = BODY_NAMES[n]
    if kind != "none" and fixed["aero_body"] not in names:
        raise ValueError(f"pantograph {name!r}: aero_body {fixed['aero_body']!r} is not one of {', '.join(names)}")
    down = range(n, 0, -1)  # flat numbering is head-first; tuples are roof-first
    return PantographParams(
        name=name, description=fixed["description"], status=fixed["status"], body_names=names,
        masses=tuple(flat[f"m{i}"] for i in down), stiffness=tuple(flat[f"k{i}"] for i in down),
        damping=tuple(flat[f"c{i}"] for i in down), head_roll=fixed["roll"],
        j1=flat.get("j1", 0.0), b=flat.get("b", 0.0), l=flat.get("l", 0.0),
        ks=flat["ks"], ds=flat["ds"], preload=flat.get("preload"), preload_choices=fixed["preload_choices"],
        contact_stiffness=flat["contact_stiffness"], aero_kind=kind, aero_coeffs=coeffs,
        aero_formula=formula, aero_body=fixed["aero_body"], air_spring_range=fixed["air_spring_range"],
        modal=fixed["modal"], catenary_mode_hz=flat.get("catenary_mode_hz"),
        m_c=flat.get("m_c"), c_c=flat.get("c_c"), contact_damping=flat.get("contact_damping", 0.0),
        values=tuple(flat.items()), catenary_rules=fixed["catenary_rules"],
    )


_NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_TERM = re.compile(rf"\s*([+-])\s*({_NUMBER})?\s*(?:(\*)\s*)?(v(?:\s*\^\s*(\d+))?)?\s*")


def parse_polynomial(text: str) -> tuple[float, ...]:
    """'0.00095*v^2 + 0.0017*v - 0.2' -> (-0.2, 0.0017, 0.00095) (no eval)."""
    body = text.strip()
    body = body if body[:1] in "+-" else "+" + body
    coeffs: dict[int, float] = {}
    pos = 0
    while pos < len(body):
        match = _TERM.match(body, pos)
        sign, number, star, var, power = match.groups() if match else (None,) * 5
        if not match or match.end() == pos or not (number or var) or (star and not (number and var)):
            raise ValueError(f"cannot read aero formula {text!r} at {body[pos:]!r} (want c*v^n + ...)")
        coef = (-1.0 if sign == "-" else 1.0) * (float(number) if number else 1.0)
        n = 0 if not var else int(power or 1)
        coeffs[n] = coeffs.get(n, 0.0) + coef
        pos = match.end()
    if not coeffs:
        raise ValueError(f"cannot read aero formula {text!r}: empty")
    return tuple(coeffs.get(i, 0.0) for i in range(max(coeffs) + 1))
