"""A previous run's files in a results folder, kept until the new run has started.

A new run moves them aside (DIR/.previous-run/) before it writes anything; once its first step
is recorded they are deleted (`drop`), and a run that never got that far (no controller came,
a controller that died at start) puts them back (`restore`) and leaves nothing of its own.
Only what a run writes or what is made from it is ever moved or deleted (RESULT_FILES,
run.json, plots/*.png, the spawned controllers' logs, the exports `plant-server export` writes
next to the trace: trace.mat, trace.npz), and only in a folder whose run.json pantocosim
wrote: a folder with such names that is not a results folder is refused, untouched.
`check_replaceable` is pantocosim.run's guard: it does not replace a run somebody else made.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from protocol.errors import ConfigError

from plant_server.results.format import EXPORT_FILES, RESULT_FILES, RUN_FILE

ASIDE = ".previous-run"
PLOTS = "plots"
SUMMARY_TMP = "summary.json.tmp"  # json_file.write_json_atomic's, left by a crash


def ours(d: Path) -> list[Path]:
    """The files and folders in `d` that a run writes."""
    names = [d / f for f in (*RESULT_FILES, RUN_FILE, SUMMARY_TMP, *EXPORT_FILES)] + \
        sorted(d.glob("controller-*.log"))
    found = [p for p in names if p.is_file()]
    plots = d / PLOTS
    if plots.is_dir() and all(p.suffix == ".png" and p.is_file() for p in plots.iterdir()):
        found.append(plots)
    return found


def _run_meta(d: Path) -> dict | None:
    try:
        meta = json.loads((d / RUN_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) and {"n_steps", "dt", "measurements", "controls"} <= set(meta) else None


def _is_results_folder(d: Path) -> bool:
    return _run_meta(d) is not None


class ResultsExist(ConfigError):
    """The folder holds a run that the caller may not replace without saying so."""


def check_replaceable(d: str | Path, by: str) -> None:
    """Raise ResultsExist when folder `d` holds a run made by other than `by` (a run of
    `plant-server run`, say, when `by` is pantocosim.run); a run of `by` itself, an empty or
    missing folder pass. A folder from before run.json named its maker counts as another's."""
    d = Path(d)
    meta = _run_meta(d)
    if meta is None or meta.get("run_by") == by:
        return
    maker = meta.get("run_by") or "an earlier pantocosim"
    when = f", started {meta['started']}" if meta.get("started") else ""
    raise ResultsExist(f"{d} holds the results of {maker} ({meta.get('scenario_name', 'a run')}{when}), which "
                       f"{by} does not replace unless told to: pass overwrite=True to replace them, or out=DIR "
                       "for a folder of its own")


class PreviousRun:
    """The previous run of folder `d`, set aside by the constructor."""

    def __init__(self, d: str | Path):
        self.dir = Path(d)
        self.aside = self.dir / ASIDE
        self.settled = False
        if not self.dir.exists():
            return
        found = ours(self.dir)
        if self.aside.is_dir():  # an attempt that never settled (killed before its first step)
            for p in found:
                _remove(p)
            return
        if not found:
            return
        if not _is_results_folder(self.dir):
            names = ", ".join(p.name for p in found)
            raise ConfigError(f"{self.dir} is not a pantocosim results folder (it has {names} but no run.json "
                              "of ours), so nothing there is replaced: give another output.dir or --out")
        self.aside.mkdir()
        for p in found:
            p.rename(self.aside / p.name)

    def drop(self) -> None:
        """The new run has started: the previous one is gone for good."""
        if not self.settled:
            self.settled = True
            shutil.rmtree(self.aside, ignore_errors=True)

    def restore(self) -> bool:
        """The new run never started: remove what it wrote and put the previous run back; True.
        With no previous run, what it wrote stays (its events say why it failed); False."""
        if self.settled:
            return False
        self.settled = True
        if not self.aside.is_dir():
            return False
        for p in ours(self.dir):
            _remove(p)
        for p in list(self.aside.iterdir()):
            p.rename(self.dir / p.name)
        self.aside.rmdir()
        return True


def _remove(p: Path) -> None:
    if p.is_dir():
        shutil.rmtree(p, ignore_errors=True)
    else:
        p.unlink(missing_ok=True)
