"""The comparison table of a study (plant-server study): the std reduction against the
reference run, the Markdown and CSV tables, the outputs written to OUT (table.md,
table.csv, study.json, figures) and the table block put into a document between the
study markers.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
from pathlib import Path

from plant_server.analysis.effort import FILTER_GAP_FLAG_PCT, HF_SHARE_FLAG_PCT, above_filter_flags
from plant_server.studies.cases import Study
from plant_server.studies.flags import FLAG_HF, FLAG_MEAN, MEAN_FLAG_PCT, mean_shift_flags
from plant_server.studies.pantographs import PANTOGRAPH_MD, add_pantograph_reductions, pantograph_columns

__all__ = ["COLUMNS", "add_reductions", "flag_warnings", "REDUCED", "sort_rows", "markdown_table", "csv_text", "write_outputs", "update_doc",
           "BEGIN", "END", "LOST_CONTACT_PCT"]

IDEAL = ("none", "head", "frame")
BEGIN, END = "<!-- study:begin -->", "<!-- study:end -->"

# (key, CSV header, Markdown header, format)
COLUMNS = (
    ("scenario", "scenario", "scenario", "{}"),
    ("controller", "controller", "controller", "{}"),
    ("speed", "speed_kmh", "speed [km/h]", "{:g}"),
    ("model", "model", "model", "{}"),
    ("actuator", "actuator", "actuator", "{}"),
    ("catenary", "catenary", "catenary", "{}"),
    ("status", "status", "status", "{}"),
    ("mean", "mean_N", "mean [N]", "{:.1f}"),
    ("std", "std_N", "std [N]", "{:.2f}"),
    ("max", "max_N", "max [N]", "{:.1f}"),
    ("min", "min_N", "min [N]", "{:.1f}"),
    ("loss_pct", "loss_pct", "loss [%]", "{:.2f}"),
    ("std_unfiltered", "std_unfiltered_N", "std unf. [N]", "{:.2f}"),
    ("head_pp_mm", "head_pp_mm", "head pp [mm]", "{:.1f}"),
    ("head_std_mm", "head_std_mm", "head std [mm]", "{:.2f}"),
    ("frame_pp_mm", "frame_pp_mm", "frame pp [mm]", "{:.1f}"),
    ("frame_std_mm", "frame_std_mm", "frame std [mm]", "{:.2f}"),
    ("control_rms", "control_rms_N", "u RMS [N]", "{:.1f}"),
    ("control_peak", "control_peak_N", "u peak [N]", "{:.0f}"),
    ("control_hf_pct", "control_above_filter_pct", "u >20 Hz [%]", "{:.0f}"),
    ("saturated_pct", "saturated_pct", "sat [%]", "{:.1f}"),
    ("std_reduction_pct", "std_reduction_pct", "std red. [%]", "{:+.1f}"),
    ("std_unfiltered_reduction_pct", "std_unfiltered_reduction_pct", "unf. red. [%]", "{:+.1f}"),
    ("head_pp_reduction_pct", "head_pp_reduction_pct", "head pp red. [%]", "{:+.1f}"),
    ("head_std_reduction_pct", "head_std_reduction_pct", "head std red. [%]", "{:+.1f}"),
    ("frame_pp_reduction_pct", "frame_pp_reduction_pct", "frame pp red. [%]", "{:+.1f}"),
    ("frame_std_reduction_pct", "frame_std_reduction_pct", "frame std red. [%]", "{:+.1f}"),
    ("flags", "flags", "flags", "{}"),
    ("segments", "segments_std_N", "std per controller [N]", "{}"),
    ("sweep_text", "sweep", "sweep", "{}"),
    ("reference", "reference", "reference", "{}"),
    ("steps", "steps", "steps", "{}"),
    ("wall_s", "wall_s", "wall [s]", "{:.1f}"),
    ("error", "error", "error", "{}"),
)
MD_KEYS = ("scenario", "controller", "speed", "model", "actuator", "catenary", "status", "std", "loss_pct",
           "std_reduction_pct", "std_unfiltered_reduction_pct", "head_pp_mm", "head_pp_reduction_pct",
           "frame_pp_reduction_pct", "control_rms", "control_peak", "control_hf_pct", "saturated_pct", "flags",
           "segments")
# the reductions against the reference run: (row key, reduction key)
REDUCED = (("std", "std_reduction_pct"), ("std_unfiltered", "std_unfiltered_reduction_pct"),
           ("head_pp_mm", "head_pp_reduction_pct"), ("head_std_mm", "head_std_reduction_pct"),
           ("frame_pp_mm", "frame_pp_reduction_pct"), ("frame_std_mm", "frame_std_reduction_pct"))


LOST_CONTACT_PCT = 50.0  # a run without contact over this share of the window is no control result


def add_reductions(rows: list[dict], baseline: str = "passive") -> list[dict]:
    """std_reduction_pct = 100 (std_ref - std) / std_ref, reference = the baseline run of the
    same (model, speed, catenary), with the same actuator when there is one. A run that lost
    the wire for LOST_CONTACT_PCT % of the window or more gets the status 'lost-contact' and
    no reduction (its std is the std of a force that is mostly zero)."""
    for r in rows:
        for who, loss in [("the pantograph", r.get("loss_pct"))] + [
                (f"pantograph {g}", r.get(f"{g}.loss_pct")) for g in r.get("groups") or ()]:
            if r.get("status") == "ok" and (loss or 0.0) >= LOST_CONTACT_PCT:
                r["status"] = "lost-contact"
                r["error"] = (f"no contact in {loss:.0f} % of the evaluation window: {who} "
                              "left the wire (unstable or saturated control)")
    refs = [r for r in rows if r["controller"] == baseline and r.get("status") == "ok"
            and (r.get("std") or r.get("groups"))]
    for r in rows:
        key = (r["model"], r["speed"], r["catenary"], r.get("layout") or "")
        same = [q for q in refs if (q["model"], q["speed"], q["catenary"], q.get("layout") or "") == key]
        ref = next((q for q in same if q["actuator"] == r["actuator"]), same[0] if same else None)
        r["reference"] = ref["scenario"] if ref else None
        add_pantograph_reductions(r, ref)
        for key, red in REDUCED:
            if ref and r.get("status") == "ok" and r.get(key) is not None and ref.get(key):
                r[red] = 100.0 * (ref[key] - r[key]) / ref[key]
            else:
                r[red] = None
        why = above_filter_flags(r.get("std_reduction_pct"), r.get("std_unfiltered_reduction_pct"),
                                 r.get("control_hf_pct")) if r["controller"] != baseline else []
        for g in (r.get("groups") or ()) if r["controller"] != baseline else ():
            why += [f"{g}: {w}" for w in above_filter_flags(r.get(f"{g}.std_reduction_pct"),
                                                            r.get(f"{g}.std_unfiltered_reduction_pct"),
                                                            r.get(f"{g}.control_hf_pct"))]
        moved = mean_shift_flags(r, ref) if r["controller"] != baseline else []
        r["flags"] = " ".join(f for f, on in ((FLAG_HF, why), (FLAG_MEAN, moved)) if on) or None
        if r.get("sweep"):
            r["sweep_text"] = " ".join(f"{k}={v:g}" for k, v in r["sweep"].items())
        r["flag_reasons"] = "; ".join(why) or None
        r["mean_reasons"] = "; ".join(moved) or None
    return rows


def flag_warnings(rows: list[dict]) -> list[str]:
    """One console line per flag of a row: content above the analysis filter (HF), a mean
    contact force away from the baseline's (MEAN)."""
    out = []
    for r in rows:
        if r.get("flag_reasons"):
            out.append(f"warning: {r['scenario']}: {r['flag_reasons']}: its std reduction may come from force "
                       "content the analysis filter hides")
        if r.get("mean_reasons"):
            out.append(f"warning: {r['scenario']}: {r['mean_reasons']}: its std reduction is at another mean "
                       "force, not like for like")
    return out


def _fmt(key: str, value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    try:
        return fmt.format(value)
    except (ValueError, TypeError):
        return str(value)


def _status_text(r: dict) -> str:
    s = r.get("status") or "?"
    return s if s == "ok" else f"**{s}**"


def markdown_table(rows: list[dict]) -> str:
    keys = [k for k in MD_KEYS if k != "catenary" or len({r["catenary"] for r in rows}) > 1]
    if not any(r.get("segments") for r in rows):  # only a study with a swap case (an A/B run) has them
        keys.remove("segments")
    spec = {k: (md, fmt) for k, _, md, fmt in COLUMNS}
    if grouped := pantograph_columns(rows, PANTOGRAPH_MD):  # several pantographs: their columns
        if all(r.get("layout") for r in rows):  # no single-pantograph run: none of its columns
            keys = [k for k in keys if k in ("scenario", "controller", "speed", "model", "actuator", "catenary",
                                             "status", "flags", "segments")]
        at = keys.index("status") + 1
        keys[at:at] = (["layout"] if len({r.get("layout") for r in rows}) > 1 else []) + [k for k, *_ in grouped]
        spec.update({k: (md, fmt) for k, _, md, fmt in grouped})
        spec["layout"] = ("pantographs", "{}")
    lines = ["| " + " | ".join(spec[k][0] for k in keys) + " |",
             "|" + "|".join("---" if k in ("scenario", "controller", "model", "actuator", "catenary", "status", "layout")
                            else "---:" for k in keys) + "|"]
    for r in rows:
        cells = [_status_text(r) if k == "status" else _fmt(k, r.get(k), spec[k][1]) for k in keys]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        lines += ["", "Failed cases:", ""]
        lines += [f"- `{r['scenario']}` ({r['status']}): {r.get('error') or ''}".replace("|", "\\|") for r in failed]
    return "\n".join(lines)


def csv_text(rows: list[dict]) -> str:
    """Every column; a study of grouped runs adds `pantographs` (the layout) and each pantograph's."""
    grouped = pantograph_columns(rows)
    columns = COLUMNS + ((("layout", "pantographs", "pantographs", "{}"), *grouped) if grouped else ())
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([c for _, c, _, _ in columns])
    for r in rows:
        w.writerow(["" if r.get(k) is None else (repr(r[k]) if isinstance(r[k], float) else r[k])
                    for k, _, _, _ in columns])
    return buf.getvalue()


def sort_rows(rows: list[dict], order: list[str]) -> list[dict]:
    ctl_order = {c: i for i, c in enumerate(dict.fromkeys(order))}
    act_class = lambda a: 0 if a in IDEAL else 1  # noqa: E731
    return sorted(rows, key=lambda r: (r.get("layout") or "", r["model"], r["catenary"], act_class(r["actuator"]),
                                       r["speed"] if isinstance(r["speed"], (int, float)) else 0.0,
                                       ctl_order.get(r["controller"], 99), r["actuator"], r["scenario"]))


def write_outputs(study: Study, rows: list[dict], out: Path, *, plots: bool = True, command: str = "",
                  doc: Path | None = None) -> dict:
    """table.md, table.csv, study.json and the figures in OUT; the block in DOC."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures: list[tuple[str, str]] = []
    if plots:
        try:
            from plant_server.studies.plots import study_figures
            figures = study_figures(rows, out, baseline=study.baseline or "passive")
        except Exception as e:  # noqa: BLE001 - the table matters more than the figures
            print(f"plant-server study: figures failed: {type(e).__name__}: {e}", file=sys.stderr)
    (out / "table.csv").write_text(csv_text(rows))
    (out / "study.json").write_text(json.dumps({"name": study.name, "title": study.title, "command": command,
                                                "sources": study.sources, "rows": rows}, indent=2,
                                               default=str) + "\n")
    md_self = _markdown(study, rows, figures, out, command)
    (out / "table.md").write_text(md_self)
    if doc is not None:
        update_doc(Path(doc), _markdown(study, rows, figures, Path(doc).parent, command, heading=False))
    return {"table_md": str(out / "table.md"), "table_csv": str(out / "table.csv"), "figures": figures}


def _markdown(study: Study, rows, figures, rel_to: Path, command: str, heading: bool = True) -> str:
    ok = sum(r.get("status") == "ok" for r in rows)
    parts = []
    if heading:
        parts += [f"# {study.title}", ""]
        if study.description:
            parts += [study.description.strip(), ""]
    parts += [f"{len(rows)} cases, {ok} ok, {len(rows) - ok} not. Regenerate with:", "",
              f"    {command}" if command else "", "",
              "std: contact force (20 Hz low-pass) over the evaluation window; loss: % of the window "
              "without contact; std red.: 100 (std_passive - std) / std_passive against the passive run of the "
              "same model and speed (positive = better; none for a run that lost the wire in >= "
              f"{LOST_CONTACT_PCT:g} % of the window: status lost-contact); unf. red.: the same on the unfiltered "
              "contact force; head pp: largest per-span peak-to-peak of the head, head/frame pp red.: its "
              "reduction (and the frame's); u RMS / u peak: the control force on the pantograph (air spring: the "
              "delivered force deviation); u >20 Hz: % of its variation above the analysis filter; sat: % of the "
              "window with the request at or beyond the actuator's range; flags HF: the reduction may come from "
              f"content above the filter (filtered reduction > unfiltered + {FILTER_GAP_FLAG_PCT:g} points, or "
              f"u >20 Hz > {HF_SHARE_FLAG_PCT:g} %); MEAN: the mean contact force is more than {MEAN_FLAG_PCT:g} % "
              "from the passive run's (a std at another mean force is not like for like). table.csv has every column (std unf., head/frame std, "
              "their reductions, max, min).", ""]
    if any(r.get("groups") for r in rows):
        parts += ["Several pantographs on one catenary: each pantograph's columns (`lead std [N]`, `trail loss "
                  "[%]`, ...) are its own, over its own evaluation window along its own position; its reductions "
                  "are against the same pantograph of the passive run with the same pantographs (model, speed, "
                  "catenary, spacing); min: the smallest filtered contact force in the window. table.csv has "
                  "every column per pantograph.", ""]
    parts += [markdown_table(rows), ""]
    from plant_server.studies.compare import lumped_vs_fe_table
    from plant_server.studies.fronts import FRONT_RULE, fronts_table
    if (versus := lumped_vs_fe_table(rows, study.baseline or "passive")):
        parts += ["### Lumped against FE", "", "The same controllers with their default parameters on the lumped "
                  "catenary and on its FE counterpart (reductions against the passive run on the same plant):", "",
                  versus, ""]
    if (front := fronts_table(rows)):
        parts += ["### Trade-off fronts", "", f"The rule that picks a point on each front: {FRONT_RULE}.", "",
                  front, ""]
    if figures:
        parts += ["## Figures", ""]
        for caption, path in figures:
            parts += [f"![{caption}]({os.path.relpath(path, rel_to)})", "", f"*{caption}*", ""]
    return "\n".join(parts)


def update_doc(doc: Path, block: str) -> None:
    """Put `block` between the study markers of `doc` (appended, with markers, if absent)."""
    text = doc.read_text() if doc.exists() else ""
    new = f"{BEGIN}\n{block.rstrip()}\n{END}"
    if BEGIN in text and END in text and text.index(BEGIN) < text.index(END):
        a, b = text.index(BEGIN), text.index(END) + len(END)
        text = text[:a] + new + text[b:]
    else:
        text = (text.rstrip() + "\n\n" if text.strip() else "") + new + "\n"
    doc.parent.mkdir(parents=True, exist_ok=True)
    tmp = doc.with_name(doc.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, doc)
