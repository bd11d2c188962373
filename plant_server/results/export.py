"""A results folder as one file for MATLAB (`.mat`, scipy.io.savemat) or numpy (`.npz`).

Every trace column becomes a variable named after the column without its unit (`k`, `t`,
`contact_force`, `z_head`, `u_force`, ...; a grouped run's `lead.contact_force` is
`lead_contact_force`, a MATLAB name has no dot; `controller` is the active controller's name per
step, a cell array in MATLAB); `units` gives each column's unit (a struct in MATLAB, a JSON
object in the npz); `summary` and `scenario` are summary.json and the scenario as run, as JSON
text (MATLAB: jsondecode(summary); numpy: json.loads(str(f["summary"]))).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from plant_server.results.folder import read_folder
from plant_server.results.json_file import replacing

__all__ = ["FORMATS", "METADATA", "export_results", "variable_name"]

FORMATS = ("mat", "npz")
METADATA = ("units", "summary", "scenario")
_MATLAB_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")


def variable_name(column: str) -> str:
    """The variable of a column: its name, which must be a MATLAB identifier (63 characters,
    a letter first, then letters, digits, _); our columns all are, once a grouped run's
    `GROUP.NAME` is written `GROUP_NAME` (`lead.contact_force` -> `lead_contact_force`,
    `u_trail.force` -> `u_trail_force`)."""
    column = column.replace(".", "_")
    if not _MATLAB_NAME.match(column) or column in METADATA:
        raise ValueError(f"trace column {column!r} cannot be a MATLAB variable (a letter, then letters, "
                         f"digits or _, at most 63; not {', '.join(METADATA)})")
    return column


def export_results(results_dir, fmt: str, out: str | Path | None = None) -> Path:
    """Write DIR's trace, units, summary and scenario as `fmt` to `out` (default DIR/trace.<fmt>)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; allowed: {', '.join(FORMATS)}")
    res = read_folder(results_dir)
    target = Path(out) if out else res.path / f"trace.{fmt}"
    names = {n: variable_name(n) for n in res.trace.names}
    if len(set(names.values())) < len(names):
        twice = sorted(n for n in names if sum(v == names[n] for v in names.values()) > 1)
        raise ValueError(f"trace columns {', '.join(twice)} would be the same variable; rename one")
    columns = {names[n]: res.trace[n] for n in res.trace.names}
    units = {names[n]: res.trace.units[n] for n in res.trace.names}
    summary = json.dumps(res.summary, allow_nan=False)
    scenario = json.dumps(res.meta.get("scenario", {}), allow_nan=False)
    with replacing(target) as tmp, open(tmp, "wb") as fh:  # savez would add .npz to a bare name
        if fmt == "mat":
            from scipy.io import savemat
            data = {n: (_cellstr(a) if a.dtype.kind == "U" else a) for n, a in columns.items()}
            savemat(fh, {**data, "units": units, "summary": summary, "scenario": scenario},
                    oned_as="column", do_compression=False)
        else:
            np.savez(fh, **columns, units=np.array(json.dumps(units)), summary=np.array(summary),
                     scenario=np.array(scenario))
    return target


def _cellstr(a: np.ndarray) -> np.ndarray:
    """A column of names as a MATLAB cell array of char (one cell per step)."""
    cells = np.empty((len(a), 1), dtype=object)
    cells[:, 0] = [str(x) for x in a]
    return cells
