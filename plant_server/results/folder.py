"""A results folder read back as one object: `read_folder(DIR)` reads any results folder, a
crashed one included (complete trace rows only; the statistics are computed in memory when the
run died before writing them). pantocosim.load_results and `plant-server export` use it."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from plant_server.results.format import EVENTS_FILE, RUN_FILE, SHADOW_FILE, SUMMARY_FILE, TRACE_FILE
from plant_server.results.trace import Trace, read_shadows, read_trace


@dataclass(frozen=True)
class RunResults:
    """`summary`: summary.json (EN 50317 statistics, controllers, segments, ...); `events`:
    events.jsonl as dicts; `trace`: the trace's columns as float64 numpy arrays by name
    (`trace.units[name]` the unit, `trace["controller"]` the active controller per step);
    `meta`: run.json (the scenario, dt, signals)."""
    path: Path
    summary: dict
    events: list[dict]
    trace: Trace
    meta: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return bool(self.summary.get("complete")) and not self.summary.get("error")

    @property
    def error(self) -> str | None:
        return self.summary.get("error")

    def to_pandas(self):
        """The trace as a pandas DataFrame (pandas needed); units in `df.attrs["units"]`."""
        return self.trace.to_pandas()

    def __repr__(self) -> str:
        cf = self.summary.get("contact_force") or {}
        stats = f", contact force std {cf['std']:.2f} N" if isinstance(cf.get("std"), float) else ""
        each = {g: (b.get("contact_force") or {}).get("std") for g, b in (self.summary.get("pantographs") or {}).items()}
        if each:  # several pantographs: each one's
            stats = ", contact force std " + ", ".join(f"{g} {v:.2f} N" if isinstance(v, float) else f"{g} -"
                                                       for g, v in each.items())
        state = "complete" if self.ok else f"failed: {self.error}" if self.error else "incomplete"
        return f"<results {self.path} ({self.trace.n_rows} steps, {state}{stats})>"


def read_folder(path) -> RunResults:
    """The results folder `path` (what `plant-server run` wrote, or its remains)."""
    rdir = Path(path)
    if not (rdir / TRACE_FILE).is_file():
        raise FileNotFoundError(f"{rdir}: no {TRACE_FILE} - is this a pantocosim results folder?")
    trace = read_trace(rdir / TRACE_FILE)
    meta = _json(rdir / RUN_FILE) or {}
    summary = _json(rdir / SUMMARY_FILE) or {}
    from plant_server.analysis.pantographs import has_statistics  # numpy only: no scipy for a read
    if not has_statistics(summary):  # the run died before its report: compute it, write nothing
        from plant_server.analysis.summary import analyse, jsonable
        shadows = read_shadows(rdir / SHADOW_FILE)
        summary = jsonable({"complete": False, **summary, **analyse(trace, meta, None, shadows=shadows)})
        summary.setdefault("notes", []).insert(0, "statistics computed from the complete rows of trace.csv "
                                                  "(the run wrote no summary)")
    return RunResults(rdir, summary, _events(rdir / EVENTS_FILE), trace, meta)


def _json(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not readable JSON ({e})") from None
    return data if isinstance(data, dict) else None


def _events(path: Path) -> list[dict]:
    """events.jsonl, one dict a line; a last line cut by a crash is left out."""
    if not path.is_file():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out
