"""pantocosim for notebooks and scripts: run a scenario in-process and get its results as
numpy arrays, read any results folder (a crashed one too), iterate a wire recording.

    import pantocosim
    r = pantocosim.run("scenarios/pd.toml", set={"plant.speed": 300})
    r.summary["contact_force"]["std"], r.trace["contact_force"], r.trace.units["contact_force"]

docs/python-api.md has a worked example. The names load on first use: `import pantocosim`
alone imports none of the simulator.
"""
from __future__ import annotations

from protocol.exports import lazy_exports

__all__ = ["run", "load_results", "load_recording", "Result", "RunError", "Frame"]

_WHERE = {
    "run": "pantocosim.running",
    "RunError": "pantocosim.running",
    "load_results": "pantocosim.results",
    "Result": "pantocosim.results",
    "load_recording": "pantocosim.recordings",
    "Frame": "pantocosim.recordings",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
