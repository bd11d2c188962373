"""Checking a run's summary against a scenario's [expect] table, and knowing before the run
which keys a summary will have (SUMMARY_SHAPE: an [expect] key that can never match is a
typo, refused with a suggestion). Pure."""
from __future__ import annotations

import difflib
from dataclasses import dataclass

# summary.json's keys: a tuple names a table's keys, LEAF a value, OPEN a list or a table whose
# keys depend on the run (controllers, segments, bands by name). tests/plant_server/promises
# checks real summaries against it, so that it cannot go stale.
LEAF, OPEN = (), None
_STATS = ("mean", "std", "max", "min", "stat_max", "stat_min", "loss_pct", "n", "filter_hz", "error")
SUMMARY_SHAPE: dict = {
    **{k: LEAF for k in ("complete", "steps", "n_steps", "last_complete_step", "wall_s", "steps_per_s", "transport",
                         "trace_sha256", "scenario_hash", "error", "rows", "trace_truncated")},
    **{k: OPEN for k in ("controllers", "segments", "periods", "shadows", "plots", "notes", "bands", "roll",
                         "realtime")},  # realtime: {factor, lateness_us: {p50, p99, max}, overruns} or null
    "step_time_us": ("p50", "p99", "max"),
    "validity": ("wave_speed_kmh", "speed_kmh", "ratio", "limit", "warning"),  # a lumped run near the wave speed
    "contact_force": _STATS, "contact_force_unfiltered": _STATS,
    "head": ("span_index", "pp_per_span", "pp_max", "pp_mean", "mean", "std", "max", "min"),
    "frame": ("span_index", "pp_per_span", "pp_max", "pp_mean", "mean", "std", "max", "min"),
    "control": ("rms", "peak", "mean", "hf_share_pct", "above_hz", "saturated_pct"),
    "passing": ("speed_m_s", "speed_kmh", "span_m", "span_hz", "harmonics_hz", "n_droppers", "dropper_spacing_m",
                "dropper_hz", "speed_varies"),
    "window": ("skip_spans", "span_m", "spans", "reduced", "x_start", "x_end", "first_span", "n", "t_start", "t_end",
               "reason"),
    "catenary": ("uplift_at_support_mm", "support_x_m", "per_support", "n"),  # the FE plant's
    "en50318": OPEN,  # the EN 50318 reference case's quantities
}
# A grouped run (several pantographs, plants/groups.py) has `pantographs.G.<key>` for each
# pantograph G, <key> one of these: the single-pantograph analysis, per pantograph.
PANTOGRAPH_SHAPE: dict = {k: SUMMARY_SHAPE[k] for k in (
    "contact_force", "contact_force_unfiltered", "head", "frame", "control", "passing", "window", "segments",
    "periods", "notes", "bands", "roll", "validity", "catenary", "en50318")}
PANTOGRAPHS = "pantographs"
SUMMARY_SHAPE[PANTOGRAPHS] = OPEN  # a table by pantograph name: key_problem looks inside


def key_problem(dotted: str) -> str | None:
    """Why `dotted` can never be a key of summary.json (with the nearest one), or None."""
    if dotted.startswith(PANTOGRAPHS + "."):
        group, _, rest = dotted[len(PANTOGRAPHS) + 1:].partition(".")
        if not group:
            return f"summary.json's {PANTOGRAPHS!r} wants a pantograph's name next ({PANTOGRAPHS}.trail.contact_force.std)"
        return _key_problem(rest, PANTOGRAPH_SHAPE, f"{PANTOGRAPHS}.{group}.") if rest else None
    return _key_problem(dotted, SUMMARY_SHAPE, "")


def _key_problem(dotted: str, shape_of: dict, where: str) -> str | None:
    top, _, rest = dotted.partition(".")
    if top not in shape_of:
        return f"summary.json has no key {where + top!r}{_nearest(top, shape_of, where)}"
    shape = shape_of[top]
    if not rest or shape is OPEN:
        return None
    second = rest.split(".")[0]
    if shape == LEAF:
        return f"summary.json's {where + top!r} is a value, it has no {second!r}"
    if second not in shape:
        return f"summary.json's {where + top!r} has no key {second!r}{_nearest(second, shape, where + top + '.')}"
    if "." in rest:
        return f"summary.json's {where}{top}.{second} is a value, it has no {rest.split('.', 1)[1]!r}"
    return None


def _nearest(key: str, allowed, prefix: str) -> str:
    close = difflib.get_close_matches(key, list(allowed), n=1)
    return f" (did you mean {prefix + close[0]!r}?)" if close else f"; it has: {', '.join(allowed)}"


@dataclass(frozen=True)
class Check:
    key: str
    expected: object
    got: object
    tolerance: str
    ok: bool
    note: str = ""


def lookup(summary: dict, dotted: str):
    node = summary
    for part in dotted.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            raise KeyError(dotted)
    return node


def check(summary: dict, expectations) -> list[Check]:
    out = []
    for e in expectations:
        try:
            got = lookup(summary, e.key)
        except KeyError:
            out.append(Check(e.key, e.value, None, "-", False, "not in summary.json"))
            continue
        if isinstance(e.value, (int, float)) and not isinstance(e.value, bool):
            if not isinstance(got, (int, float)) or isinstance(got, bool):
                out.append(Check(e.key, e.value, got, "-", False, "not a number"))
                continue
            allowed = max(e.abs or 0.0, (e.rel or 0.0) * abs(e.value))
            tol = " / ".join(t for t in (e.abs is not None and f"abs {e.abs:g}" or "",
                                         e.rel is not None and f"rel {e.rel:g}" or "") if t)
            out.append(Check(e.key, e.value, got, tol, abs(got - e.value) <= allowed))
        else:
            out.append(Check(e.key, e.value, got, "exact", got == e.value))
    return out


def table(checks: list[Check], only_failed: bool = False) -> str:
    rows = [c for c in checks if not (only_failed and c.ok)]
    fmt = lambda v: f"{v:.6g}" if isinstance(v, float) else str(v)  # noqa: E731
    cells = [("", "key", "expected", "got", "tolerance", "")] + [
        ("ok" if c.ok else "FAIL", c.key, fmt(c.expected), fmt(c.got), c.tolerance, c.note) for c in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(6)]
    return "\n".join("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip() for r in cells)
