"""What a study row's flags say (the table's `flags` column, the figures' markers, the console's
warnings): HF, the std reduction may come from content above the analysis filter
(analysis/effort.py says when); MEAN, the row's mean contact force is not its baseline's.
"""
from __future__ import annotations

__all__ = ["FLAG_HF", "FLAG_MEAN", "MEAN_FLAG_PCT", "mean_shift_flags", "flagged"]

FLAG_HF = "HF"  # the reduction may come from content above the analysis filter (analysis/effort.py)
FLAG_MEAN = "MEAN"  # the mean contact force is not the baseline's: a std at another mean is not like for like
MEAN_FLAG_PCT = 3.0  # % of the baseline's mean contact force (EN 50367 fixes the mean; the std scales with it)


def mean_shift_flags(row: dict, ref: dict | None) -> list[str]:
    """Why `row`'s mean contact force (each pantograph's, on a grouped plant) is not its
    reference's: more than MEAN_FLAG_PCT % away ([] when it is within, or nothing to compare)."""
    if not ref or row.get("status") != "ok" or row is ref:
        return []
    why = []
    for who, key in [("", "mean")] + [(f"{g}: ", f"{g}.mean") for g in row.get("groups") or ()]:
        mine, theirs = row.get(key), ref.get(key)
        if mine is not None and theirs and abs(mine - theirs) > MEAN_FLAG_PCT / 100.0 * abs(theirs):
            why.append(f"{who}mean contact force {mine:.1f} N against the baseline's {theirs:.1f} N "
                       f"({100.0 * (mine - theirs) / theirs:+.1f} %, more than {MEAN_FLAG_PCT:g} %)")
    return why


def flagged(row, flag: str) -> bool:
    """The row carries `flag` (FLAG_HF, FLAG_MEAN) in its flags."""
    return flag in (row.get("flags") or "").split()
