"""Statistics per controller segment of a run (a swap makes a run an A/B experiment), and of
what each shadow controller asked for. Pure functions on numpy arrays.

A segment is a stretch of consecutive trace rows answered by one controller. Its contact
force statistics are the run's own (contact.force_statistics of the force low-passed over the
whole record, so a segment boundary adds no filter transient) restricted to the rows that lie
both in the segment and in the EN 50317 evaluation window.

A shadow's control is never applied: the plant did not feel it. What can be said is what it
asked for, beside what the active controller asked for at the same steps; that is all the
shadow block holds, labelled so (no contact force: there is none for a shadow).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from plant_server.analysis.contact import force_statistics

__all__ = ["controller_segments", "segment_blocks", "shadow_blocks", "SHADOW_NOTE"]

SHADOW_NOTE = ("a shadow's control is not applied: these are statistics of the control it requested, "
               "beside the active controller's request at the same steps, over the window steps it answered")


def controller_segments(names: Sequence[str]) -> list[tuple[str, int, int]]:
    """(name, first row, last row) of each run of equal names, in order."""
    names = np.asarray(names)
    if names.size == 0:
        return []
    cuts = np.flatnonzero(names[1:] != names[:-1]) + 1
    starts = np.concatenate(([0], cuts))
    ends = np.concatenate((cuts - 1, [names.size - 1]))
    return [(str(names[a]), int(a), int(b)) for a, b in zip(starts, ends)]


def _coverage(k, t, x, m: np.ndarray, span: float | None, window_n: int) -> dict[str, Any]:
    idx = np.flatnonzero(m)
    if not idx.size:
        return {"n": 0, "from_step": None, "to_step": None, "t_start": None, "t_end": None,
                "x_start": None, "x_end": None, "spans": 0.0 if span else None, "share": 0.0}
    a, b = idx[0], idx[-1]
    cover = {"n": int(idx.size), "from_step": int(k[a]), "to_step": int(k[b]),
             "t_start": float(t[a]), "t_end": float(t[b]), "x_start": None, "x_end": None, "spans": None,
             "share": idx.size / window_n if window_n else None}
    if x is not None:
        cover.update(x_start=float(x[a]), x_end=float(x[b]))
        if span:
            cover["spans"] = float(x[b] - x[a]) / span
    return cover


def segment_blocks(k, t, x, names, stat_force, raw_force, mask, span: float | None) -> list[dict]:
    """One block per controller segment: name, from_step, to_step, the part of the evaluation
    window it covers (`window`), its contact_force statistics and notes."""
    mask = np.asarray(mask, bool)
    window_n = int(mask.sum())
    out = []
    for name, a, b in controller_segments(names):
        seg = np.zeros(mask.size, bool)
        seg[a:b + 1] = True
        m = seg & mask
        cover = _coverage(k, t, x, m, span, window_n)
        notes = []
        if cover["n"] == 0:
            notes.append("the segment lies outside the evaluation window: no statistics")
        elif cover["spans"] is not None and cover["spans"] < 1.0:
            notes.append(f"the segment covers {cover['spans']:.2f} span of the evaluation window, less than one "
                         "span: its statistics do not average over a span's stiffness variation and compare "
                         "poorly with whole-window values")
        out.append({"name": name, "from_step": int(k[a]), "to_step": int(k[b]), "window": cover,
                    "contact_force": force_statistics(stat_force, raw_force, m), "notes": notes})
    return out


def _stats(v: np.ndarray) -> dict[str, Any]:
    if not v.size:
        return {"mean": None, "std": None, "max": None, "min": None, "rms": None}
    return {"mean": float(v.mean()), "std": float(v.std()), "max": float(v.max()), "min": float(v.min()),
            "rms": float(np.sqrt(np.mean(v * v)))}


def shadow_blocks(k, mask, active: Mapping[str, np.ndarray], units: Mapping[str, str],
                  shadows: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> list[dict]:
    """One block per shadow: the steps it answered, and per control the statistics of its
    requested value and of the active controller's over the window steps it answered.
    `active`: control name -> the trace's u_<name> column; `shadows`: name -> (k, U rows)."""
    k = np.asarray(k, dtype=np.int64)  # increasing: one row per step written
    mask = np.asarray(mask, bool)
    controls = list(active)
    out = []
    for name, (ks, u) in shadows.items():
        ks = np.asarray(ks, dtype=np.int64)
        at = np.minimum(np.searchsorted(k, ks), max(k.size - 1, 0))
        keep = (k[at] == ks) & mask[at] if k.size else np.zeros(ks.size, bool)
        rows = at[keep]
        block: dict[str, Any] = {"name": name, "answered": int(ks.size), "window_steps": int(keep.sum()),
                                 "requested_control": {}, "notes": [SHADOW_NOTE]}
        for j, c in enumerate(controls):
            s = np.asarray(u, float).reshape(len(ks), -1)[keep, j]
            a = np.asarray(active[c], float)[rows]
            d = s - a
            block["requested_control"][c] = {
                "unit": units.get(c, ""), "shadow": _stats(s), "active": _stats(a),
                "difference_rms": float(np.sqrt(np.mean(d * d))) if d.size else None}
        out.append(block)
    return out
