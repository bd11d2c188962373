"""docs/fe-validation.md's section "Thesis chapter 8: lumped against FE": the std of the
contact force against speed for the lumped 2- and 3-mass models and the FE plant, where they
part, and the catenaries' lowest modes (the numbers validation/fe.py computes, data["ch8"])."""

from __future__ import annotations

__all__ = ["render_ch8", "CH8_HEADING"]

CH8_HEADING = "## Thesis chapter 8: lumped against FE"


def _below_parting(rows: list[dict], key: str, speed: float, rel: float) -> str:
    """' Below that, it also differs by more than rel at ...' or ''."""
    off = [r for r in rows if r["speed"] < speed and abs(r[key] / r["fe"] - 1.0) > rel]
    if not off:
        return ""
    said = ", ".join(f"{r['speed']:g} km/h ({r[key] / r['fe']:.2f} x FE)" for r in off)
    return f" Below that it also differs by more than {100 * rel:.0f} % at {said}."


def render_ch8(data) -> str:
    ch8 = data["ch8"]
    rows, cat, mode = ch8["rows"], ch8["catenary"], ch8["modal"]
    lines = [CH8_HEADING, "",
             f"std of the contact force (20 Hz, spans 4-7 of 10, i.e. `skip_spans = 3`) against speed, the "
             f"thesis pantograph (`thesis-2mass`, {ch8['preload']:g} N preload, closed knee, its aerodynamic uplift) "
             f"on {cat}: the lumped 2-mass model (k(x) spring, `catenary = \"{cat}\"`), the lumped 3-mass model "
             f"(`thesis-3mass`, modal mass m_c = {mode['m_c']:.1f} kg on the catenary's lowest mode, "
             f"{mode['target_hz']:.3f} Hz, below) and the FE plant (`fe:{cat}`). {cat} because the thesis's "
             f"comparison, and the 0.80 Hz it took from it, is on a {ch8['span']:g} m span: this is the thesis's own "
             f"{ch8['span']:g} m catenary, run with the thesis pantograph as in its Table 3.2 (EN 50318's 60 m line "
             f"belongs to the reference pantograph). Wave speed of the contact wire: sqrt({ch8['tension']:g} / "
             f"{ch8['rho']:g}) = {ch8['c_kmh'] / 3.6:.1f} m/s = {ch8['c_kmh']:.0f} km/h; the sweep stops at "
             f"{rows[-1]['frac']:.2f} of it.", "",
             f"![std against speed]({data['figures'].get('ch8', 'img/fe_ch8_std_vs_speed.png')})", "",
             "| speed [km/h] | v / c | FE [N] | 2-mass [N] | 3-mass [N] | 2-mass / FE | 3-mass / FE | FE loss [%] |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['speed']:g} | {r['frac']:.2f} | {r['fe']:.1f} | {r['l2']:.1f} | {r['l3']:.1f} | "
                     f"{r['l2'] / r['fe']:.2f} | {r['l3'] / r['fe']:.2f} | {r['fe_loss']:.2f} |")
    lines.append("")
    rel = ch8["parting_rel"]
    for key, label in (("l2", "2-mass"), ("l3", "3-mass")):
        p = ch8["parting"][key]
        if p["speed"] is None:
            off = _below_parting(rows, key, float("inf"), rel)
            lines.append(f"- The lumped {label} model stays within {100 * rel:.0f} % of the FE std over the whole sweep."
                         if not off else f"- The lumped {label} model does not part from the FE one for good (within "
                         f"{100 * rel:.0f} % at the highest speed of the sweep)." + off.replace("Below that it also",
                                                                                               "It"))
        elif p["speed"] <= rows[0]["speed"]:
            lines.append(f"- The lumped {label} model differs from the FE one by more than {100 * rel:.0f} % already at "
                         f"the lowest speed of the sweep ({rows[0]['speed']:g} km/h, v/c = {rows[0]['frac']:.2f}).")
        else:
            lines.append(f"- The lumped {label} model parts from the FE one (their std differ by more than "
                         f"{100 * rel:.0f} %, and keep differing, from there on) at **{p['speed']:.0f} km/h = "
                         f"{p['frac']:.2f} of the wave speed** (linear interpolation between the sampled speeds)."
                         + _below_parting(rows, key, p["speed"], rel))
    lines.append("")
    lines.append("The thesis found the lumped model good to about 60 % of the wave speed. The FE catenary's SYT "
                 "data are partly representative (bending stiffness, stitch mass, damping; last section), which "
                 "bears on where exactly the curves part. The criterion "
                 f"(a {100 * rel:.0f} % difference in std) is ours, fixed before the sweep was run.")
    lines += ["", "### The catenaries' lowest modes (the 3-mass model's target)", "",
              "`thesis-3mass` puts its modal mass on the lowest vertical eigenfrequency of the catenary it runs on "
              "(`models/pantograph/modal.py` modal_target; `catenary_mode_hz` overrides it; the `analytic` catenary "
              "has no wires and keeps the thesis's 0.80 Hz). That frequency is the FE plant's own: K phi = "
              "(2 pi f)^2 M phi on its matrices (10 spans, undamped, droppers linear), scipy's eigsh in shift-invert "
              "mode (`models/fe/modes.py`, cached on disk). Each span's first string mode becomes a band of one mode "
              "per span: at its top neighbouring spans move in opposition and the supports are nodes, which is the "
              "span string of both wires, sqrt((T_c + T_m)/(rho_c + rho_m)) / 2L; at its bottom all spans move "
              "together and the contact wire moves at the supports too (a soft steady arm holds it there), which "
              "makes the lowest mode lower. Tests (`tests/plant_server/models/fe/test_fe_modes.py`): bare wires "
              "give the taut strings' n c / 2L to 1e-6; EN 50318's band top is the string rule within 0.5 %.", "",
              "| catenary | span [m] | lowest mode [Hz] | top of the first band [Hz] | string rule [Hz] |",
              "|---|---:|---:|---:|---:|"]
    for m in ch8["modes"]:
        lines.append(f"| {m['name']} | {m['span']:g} | **{m['lowest']:.3f}** | {m['top']:.3f} | {m['rule']:.3f} |")
    own = next(m for m in ch8["modes"] if m["name"] == cat)
    lines += ["", f"On the {own['span']:g} m {cat} the lowest mode meets the thesis's 0.80 Hz within "
              f"{100 * abs(own['lowest'] / 0.80 - 1):.0f} %; the stitch wires of the SYT catenaries lift the "
              "band's top above the rule by about 2 %.", "", ""]
    return "\n".join(lines)
