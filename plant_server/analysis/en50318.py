"""A run's EN 50318 quantities against the standard's ranges (data/en50318.toml [ranges]).

Conventions (the numbers in summary.json mean exactly this): the block ``en50318`` exists
when the run is the reference pantograph (``en50318-2mass``) on the reference catenary
(``fe:en50318``) at a constant speed the data gives ranges for (250, 300 km/h). It holds
the eight quantities (contact_force mean, std, stat_max, stat_min, max, min, loss_pct and
catenary uplift_at_support_mm), each with its range and whether it lies inside, and
``reference_case``: true only if nothing that EN 50318 fixes was changed - the catenary's
and the pantograph's values as the data give them, no control force, the two central spans
of ten evaluated, the force filtered at 20 Hz; ``differs`` lists what was changed
(numerical settings, the element size and the time step, are not checked).
"""
from __future__ import annotations

import math
import tomllib
from typing import Any, Mapping

__all__ = ["QUANTITIES", "en50318_ranges", "en50318_check", "check_lines", "inside"]

# (key, where in the summary, label, unit)
QUANTITIES = (("mean", "contact_force", "mean", "N"), ("std", "contact_force", "std", "N"),
              ("stat_max", "contact_force", "stat_max = mean + 3 std", "N"),
              ("stat_min", "contact_force", "stat_min = mean - 3 std", "N"),
              ("max", "contact_force", "actual max", "N"), ("min", "contact_force", "actual min", "N"),
              ("uplift_at_support_mm", "catenary", "uplift at the support", "mm"),
              ("loss_pct", "contact_force", "contact loss", "%"))
CATENARY, PANTOGRAPH, FILTER_HZ = "fe:en50318", "en50318-2mass", 20.0
NUMERICAL = ("element_size", "name", "source", "presag_unit", "damping_source")


def en50318_ranges() -> dict[str, dict[str, list[float]]]:
    """[ranges] of data/en50318.toml: speed ('250', '300') -> quantity -> [lo, hi]."""
    from plant_server.models.fe.params import EN50318_FILE  # only for runs of the reference case
    with open(EN50318_FILE, "rb") as fh:
        return tomllib.load(fh)["ranges"]


def inside(value, lo: float, hi: float) -> bool:
    """value in [lo, hi] (a nanonewton of rounding either way)."""
    return value is not None and lo - 1e-9 <= value <= hi + 1e-9


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    if isinstance(a, (int, float)) and not math.isfinite(a):
        return str(b) == "inf"
    return a == b


def _differs(model: Mapping, window: Mapping, filter_hz, controlled: bool) -> list[str]:
    from plant_server.models.fe.params import fe_catenary_params
    from plant_server.models.pantograph.params import load_params

    out = []
    got = (model.get("catenary") or {}).get("parameters") or {}
    for key, ref in fe_catenary_params(CATENARY).items():
        if key not in NUMERICAL and key != "dropper_positions" and not _same(ref, got.get(key)):
            out.append(f"catenary {key} = {got.get(key)!r} (reference {ref!r})")
    ref_values = load_params(PANTOGRAPH).as_dict()["values"]
    values = (model.get("parameters") or {}).get("values") or {}
    out += [f"pantograph {k} = {values.get(k)!r} (reference {v!r})" for k, v in ref_values.items()
            if not _same(v, values.get(k))]
    if controlled:
        out.append("a control force acted")
    spans, span = int(got.get("spans") or 0), float(got.get("span") or 0.0)
    central = ((spans // 2 - 1) * span, (spans // 2 + 1) * span)
    if window.get("reduced") or (window.get("x_start"), window.get("x_end")) != central:
        out.append(f"evaluation window x = {window.get('x_start')}..{window.get('x_end')} m "
                   f"(reference: the two central spans, {central[0]:g}..{central[1]:g} m)")
    if filter_hz != FILTER_HZ:
        out.append(f"filter {filter_hz} Hz (reference {FILTER_HZ:g} Hz)")
    return out


def en50318_check(result: Mapping, model: Mapping, filter_hz, controlled: bool) -> dict | None:
    """The ``en50318`` block for the analysis ``result`` of a run of plant description
    ``model`` (plant.describe()); None when the run is not of the reference pantograph and
    catenary at a speed with ranges."""
    speed = model.get("speed") or {}
    if (model.get("catenary") or {}).get("name") != CATENARY or model.get("model") != PANTOGRAPH \
            or speed.get("kind") != "constant":
        return None
    ranges = en50318_ranges().get(f"{float(speed['v_kmh']):g}")
    if ranges is None:
        return None
    quantities: dict[str, Any] = {}
    for key, block, _, unit in QUANTITIES:
        value = (result.get(block) or {}).get(key)
        lo, hi = ranges[key]
        quantities[key] = {"value": value, "range": [lo, hi], "unit": unit,
                           "inside": inside(value, lo, hi)}
    differs = _differs(model, result.get("window") or {}, filter_hz, controlled)
    return {"speed_kmh": float(speed["v_kmh"]), "reference_case": not differs, "differs": differs,
            "quantities": quantities, "inside": sum(q["inside"] for q in quantities.values()),
            "of": len(quantities), "ranges": f"data/en50318.toml [ranges.{float(speed['v_kmh']):g}]"}


def check_lines(block: Mapping) -> list[str]:
    """The block as console lines: each quantity, its range, in/OUT."""
    head = (f"EN 50318 at {block['speed_kmh']:g} km/h: {block['inside']} of {block['of']} inside the "
            f"standard's ranges ({block['ranges']})")
    if not block["reference_case"]:
        head += " - NOT the reference case: " + "; ".join(block["differs"])
    lines = [head]
    for key, _, label, unit in QUANTITIES:
        q = block["quantities"][key]
        value = "-" if q["value"] is None else f"{q['value']:.2f}" if unit == "%" else f"{q['value']:.1f}"
        lo, hi = q["range"]
        lines.append(f"  {label:<24} {value:>7} {unit:<2}  range {lo:g} .. {hi:g}  {'in' if q['inside'] else 'OUT'}")
    return lines
