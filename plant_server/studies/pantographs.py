"""A study of grouped runs (several pantographs on one catenary, issue #27): each pantograph's
numbers in the row of its run, under `G.<key>` (`trail.std`, `lead.loss_pct`), computed from
its own block of summary.json (`pantographs.G`) as a single pantograph's row is from the
summary; its reductions against the same pantograph of the reference run; the table's
columns per pantograph. Pure.
"""
from __future__ import annotations

from typing import Callable, Mapping, Sequence

__all__ = ["PANTOGRAPH_COLUMNS", "PANTOGRAPH_MD", "pantograph_metrics", "groups_of", "pantograph_row",
           "pantograph_columns", "add_pantograph_reductions", "pantograph_segments"]

# (key, CSV header, Markdown header, format): per pantograph G, the row key `G.<key>`, the CSV
# header `G_<header>`, the Markdown header `G <header>`
PANTOGRAPH_COLUMNS = (
    ("mean", "mean_N", "mean [N]", "{:.1f}"),
    ("std", "std_N", "std [N]", "{:.2f}"),
    ("max", "max_N", "max [N]", "{:.1f}"),
    ("min", "min_N", "min [N]", "{:.1f}"),
    ("loss_pct", "loss_pct", "loss [%]", "{:.2f}"),
    ("std_unfiltered", "std_unfiltered_N", "std unf. [N]", "{:.2f}"),
    ("head_pp_mm", "head_pp_mm", "head pp [mm]", "{:.1f}"),
    ("head_std_mm", "head_std_mm", "head std [mm]", "{:.2f}"),
    ("frame_pp_mm", "frame_pp_mm", "frame pp [mm]", "{:.1f}"),
    ("uplift_mm", "uplift_at_support_mm", "uplift [mm]", "{:.1f}"),
    ("control_rms", "control_rms_N", "u RMS [N]", "{:.1f}"),
    ("control_hf_pct", "control_above_filter_pct", "u >20 Hz [%]", "{:.0f}"),
    ("saturated_pct", "saturated_pct", "sat [%]", "{:.1f}"),
    ("std_reduction_pct", "std_reduction_pct", "std red. [%]", "{:+.1f}"),
    ("std_unfiltered_reduction_pct", "std_unfiltered_reduction_pct", "unf. red. [%]", "{:+.1f}"),
    ("head_pp_reduction_pct", "head_pp_reduction_pct", "head pp red. [%]", "{:+.1f}"),
)
# what the Markdown table shows of each pantograph (table.csv has every column above)
PANTOGRAPH_MD = ("loss_pct", "std", "min", "head_pp_mm", "std_reduction_pct", "head_pp_reduction_pct")


def groups_of(rows: Sequence[Mapping]) -> list[str]:
    """The pantographs of the grouped rows, in the order they first appear (plant order)."""
    out: list[str] = []
    for r in rows:
        for g in r.get("groups") or ():
            if g not in out:
                out.append(g)
    return out


def pantograph_metrics(summary: Mapping, block_metrics: Callable[[Mapping], dict]) -> dict:
    """A grouped run's row numbers: `groups`, and `G.<key>` of `block_metrics(pantographs.G)`."""
    blocks = summary.get("pantographs") or {}
    m: dict = {"groups": list(blocks)}
    for g, block in blocks.items():
        own = block_metrics(block)
        own["uplift_mm"] = (block.get("catenary") or {}).get("uplift_at_support_mm")
        m.update({f"{g}.{k}": v for k, v in own.items()})
    if text := pantograph_segments(summary):
        m["segments"] = text
    return m


def pantograph_segments(summary: Mapping) -> str | None:
    """`trail: passive 68.66 → lqr 12.30` for each pantograph whose controller was swapped."""
    by_group: dict[str, list[Mapping]] = {}
    for seg in summary.get("segments") or []:
        by_group.setdefault(seg.get("group") or "", []).append(seg)
    parts = []
    for g, segs in by_group.items():
        if len(segs) > 1:
            parts.append(f"{g}: " + " → ".join(
                f"{s['name']} {s['contact_force']['std']:.2f}" if (s.get("contact_force") or {}).get("std") is not None
                else f"{s['name']} -" for s in segs))
    return "; ".join(parts) or None


def pantograph_row(row: Mapping, group: str) -> dict:
    """The row as if pantograph `group` alone had run: its `group.<key>` numbers as `<key>`."""
    out = {k: v for k, v in row.items() if "." not in k}
    prefix = f"{group}."
    out.update({k[len(prefix):]: v for k, v in row.items() if k.startswith(prefix)})
    return out


def pantograph_columns(rows: Sequence[Mapping], keys: Sequence[str] | None = None) -> list[tuple]:
    """The table's columns per pantograph of the grouped rows: (row key, CSV, Markdown, format)."""
    spec = {k: (csv, md, fmt) for k, csv, md, fmt in PANTOGRAPH_COLUMNS}
    return [(f"{g}.{k}", f"{g}_{spec[k][0]}", f"{g} {spec[k][1]}", spec[k][2])
            for g in groups_of(rows) for k in (keys or spec)]


REDUCED = (("std", "std_reduction_pct"), ("std_unfiltered", "std_unfiltered_reduction_pct"),
           ("head_pp_mm", "head_pp_reduction_pct"))


def add_pantograph_reductions(row: dict, ref: Mapping | None) -> None:
    """Each pantograph's reductions against the same pantograph of the reference run (None
    without one, or for a row that did not run)."""
    for g in row.get("groups") or ():
        for key, red in REDUCED:
            mine, theirs = row.get(f"{g}.{key}"), (ref or {}).get(f"{g}.{key}")
            row[f"{g}.{red}"] = (100.0 * (theirs - mine) / theirs
                                 if ref and row.get("status") == "ok" and mine is not None and theirs else None)
