"""Read a run's ``trace.csv`` into numpy arrays.

The file (written by ``plant_server.results.recorder``; its layout: ``plant_server.results.format``) is plain CSV: one header line
``k,t [s],name [unit],...,u_name [unit]`` and then one row per exchange step with
every value written as Python ``repr`` (exact float64, ``nan``/``inf`` allowed).
A run killed mid-write can leave a last line without its newline (or a tail of
NUL bytes after a power loss); that line is *not* a complete row and is ignored.
Every newline-terminated row must be well formed, otherwise :func:`read_trace`
raises ``ValueError`` naming the file and the line.

Parsing is ``numpy.loadtxt`` (numpy's C parser) on a few MB of rows at a time, about
6 s for 1e6 rows x 12 columns; what stays in memory is the columns' arrays (8 bytes a
value), so pass ``columns=`` to convert only the columns you need.
"""
from __future__ import annotations

import io
import math
import os
import re
from dataclasses import dataclass, field
from typing import Iterable, Iterator, Mapping

import numpy as np

from plant_server.results.format import TEXT_COLUMNS

__all__ = ["Trace", "read_trace", "read_shadows", "trace_names", "split_header_field"]

_FIELD_RE = re.compile(r"^(?P<name>.*?)\s*\[(?P<unit>[^\[\]]*)\]\s*$")


def split_header_field(field_text: str) -> tuple[str, str]:
    """``"contact_force [N]"`` -> ``("contact_force", "N")``; no brackets -> unit ``""``."""
    text = field_text.strip().strip('"').strip()
    m = _FIELD_RE.match(text)
    if m:
        return m.group("name").strip(), m.group("unit").strip()
    return text, ""


@dataclass(frozen=True)
class Trace:
    """The complete rows of a trace file.

    ``columns[name]`` is a float64 array (one value per complete row) keyed by the
    column name without its unit; ``units[name]`` is the unit text (``""`` when the
    header gave none). ``last_complete_step`` is ``k`` of the last complete row
    (``None`` for a file with a header only). ``truncated`` says an incomplete
    last line was dropped. ``complete_nbytes`` is the length of the file prefix
    holding the header and the complete rows (what ``trace_sha256`` hashes).
    """

    path: str
    names: tuple[str, ...]
    columns: Mapping[str, np.ndarray]
    units: Mapping[str, str]
    n_rows: int
    last_complete_step: int | None
    truncated: bool = False
    complete_nbytes: int = 0
    header: tuple[str, ...] = field(default=())

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(
                f"{self.path}: no column {name!r}; columns are {', '.join(self.columns)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    def __iter__(self) -> Iterator[str]:
        return iter(self.columns)

    def __len__(self) -> int:
        return self.n_rows

    def get(self, name: str, default=None):
        return self.columns.get(name, default)

    @property
    def k(self) -> np.ndarray:
        """The step index column as int64."""
        return self["k"].astype(np.int64)

    @property
    def measurements(self) -> list[str]:
        return [n for n in self.names if n not in ("k", "t") and not n.startswith("u_")]

    def to_pandas(self):
        """A pandas DataFrame of the columns (pandas is optional: an ImportError saying so);
        the units in ``df.attrs["units"]``."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_pandas() needs pandas: pip install pandas") from None
        df = pd.DataFrame({n: self.columns[n] for n in self.names})
        df.attrs["units"] = dict(self.units)
        return df

    @property
    def controls(self) -> list[str]:
        return [n for n in self.names if n.startswith("u_")]


def _line_number_of_offset(data: bytes, offset: int) -> int:
    return data.count(b"\n", 0, offset) + 1


def _find_bad_line(path: str, lines: list[str], first_line_no: int, header: list[str],
                   usecols: list[int] | None) -> str:
    """Slow path, only after the fast parser failed: name the first bad line."""
    ncol = len(header)
    wanted = range(ncol) if usecols is None else usecols
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        parts = line.rstrip("\r").split(",")
        lineno = first_line_no + i
        if len(parts) != ncol:
            return (f"{path}:{lineno}: expected {ncol} comma-separated values "
                    f"(as in the header), found {len(parts)}")
        for j in wanted:
            try:
                float(parts[j])
            except ValueError:
                return (f"{path}:{lineno}: column {header[j]!r}: "
                        f"{parts[j].strip()!r} is not a number")
    return f"{path}: could not parse the rows"




_CHUNK_BYTES = 1 << 22  # rows parsed at a time (~4 MB of text): memory is the arrays, not the text


def _header(path: str, line: bytes) -> tuple[list[str], list[str], dict[str, str]]:
    """(fields, names, units) of the header line (without its newline)."""
    try:
        header_text = line.decode("utf-8").rstrip("\r")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}:1: header is not UTF-8 text ({exc})") from None
    header = [h.strip() for h in header_text.split(",")]
    if not header or any(not h for h in header):
        raise ValueError(f"{path}:1: empty column name in header {header_text!r}")
    names: list[str] = []
    units: dict[str, str] = {}
    for h in header:
        name, unit = split_header_field(h)
        if not name:
            raise ValueError(f"{path}:1: column {h!r} has no name")
        if name in units:
            raise ValueError(f"{path}:1: column name {name!r} appears twice in the header")
        names.append(name)
        units[name] = unit
    return header, names, units


def _complete_lines(fh, first: bytes) -> Iterator[tuple[list[bytes], bytes]]:
    """(newline-terminated lines, b"") per ~_CHUNK_BYTES of the file, then ([], tail): the tail
    is what follows the last newline (a row cut by a crash), b"" when the file ends with one."""
    carry = first
    while True:
        block = fh.readlines(_CHUNK_BYTES)
        if carry:
            block.insert(0, carry)
            carry = b""
        if not block:
            yield [], b""
            return
        if not block[-1].endswith(b"\n"):  # only at the end of the file
            yield block[:-1], b""
            yield [], block[-1]
            return
        yield block, b""


def _parse_rows(path: str, lines: list[bytes], lineno: int, header: list[str], usecols, n_names: int):
    """The float64 rows (ndmin 2) of complete lines that start at line `lineno`."""
    raw = b"".join(lines)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}:{lineno - 1 + _line_number_of_offset(raw, exc.start)}: not UTF-8 text") from None
    if not text.strip():
        return None, text
    try:
        arr = np.loadtxt(io.StringIO(text), delimiter=",", dtype=np.float64, ndmin=2, usecols=usecols,
                         comments=None)
    except ValueError:
        arr = None
    if arr is not None and usecols is None and arr.shape[1] != n_names:
        arr = None
    if arr is not None and text.count(",") != arr.shape[0] * (n_names - 1):
        arr = None  # some row has a different number of fields (usecols hides it)
    if arr is None:
        raise ValueError(_find_bad_line(path, text.split("\n"), lineno, header, usecols))
    return arr, text


def read_trace(path: str | os.PathLike, columns: Iterable[str] | None = None) -> Trace:
    """Read ``trace.csv`` (complete rows only).

    ``columns``: optional names (without units) to convert; the others are skipped
    (``k`` and ``t`` are always read). Names asked for but absent are ignored, so a
    caller can ask for optional columns and test ``name in trace``.
    Raises ``ValueError`` (with the file and line) for a malformed file.

    The rows are parsed a few MB at a time: what is held is the arrays of the columns
    asked for (8 bytes a value), never the file's text, so a run of 10^7 steps can be read.
    """
    path = os.fspath(path)
    with open(path, "rb") as fh:
        first = fh.readline()
        bom = 3 if first.startswith(b"\xef\xbb\xbf") else 0
        if not first[bom:].rstrip(b"\x00").strip() and not fh.peek(1):
            raise ValueError(f"{path}:1: empty trace file (no header line)")
        if not first.endswith(b"\n"):
            if not first[bom:].rstrip(b"\x00").strip():
                raise ValueError(f"{path}:1: empty trace file (no header line)")
            raise ValueError(f"{path}:1: the header line is incomplete (no newline); "
                             "the run stopped before writing its first row")
        header, names, units = _header(path, first[bom:-1])

        wanted = set(names) if columns is None else set(columns) | {"k", "t"}
        text_cols = [i for i, n in enumerate(names) if n in TEXT_COLUMNS and n in wanted]
        if columns is None and not text_cols:
            usecols = None
            keep = names
        else:
            usecols = [i for i, n in enumerate(names) if n in wanted and n not in TEXT_COLUMNS]
            keep = [names[i] for i in usecols]

        pieces: list[np.ndarray] = []  # per chunk: its rows of the columns kept
        texts: dict[int, list[np.ndarray]] = {i: [] for i in text_cols}
        complete_nbytes, lineno, tail = len(first), 2, b""
        for lines, tail in _complete_lines(fh, b""):
            if not lines:
                continue
            arr, text = _parse_rows(path, lines, lineno, header, usecols, len(names))
            complete_nbytes += sum(map(len, lines))
            lineno += len(lines)
            if arr is None:
                continue
            pieces.append(arr)
            for i in text_cols:  # e.g. the active controller's name: kept as strings
                texts[i].append(np.array([line.split(",")[i] for line in text.split("\n") if line.strip()]))
    truncated = bool(tail.rstrip(b"\x00").strip()) or tail.endswith(b"\x00")

    n_rows = sum(int(p.shape[0]) for p in pieces)
    cols = {}
    for j, name in enumerate(keep):  # one column at a time: the pieces go as it is built
        cols[name] = np.concatenate([p[:, j] for p in pieces]) if pieces else np.empty(0, dtype=np.float64)
    del pieces
    for i in text_cols:
        cols[names[i]] = np.concatenate(texts.pop(i)) if n_rows else np.array([], dtype=str)
        keep = keep + [names[i]]
        usecols = (usecols or []) + [i]
    last_k: int | None = None
    if n_rows and "k" in cols:
        kv = float(cols["k"][-1])
        if math.isfinite(kv):
            last_k = int(kv)
    return Trace(
        path=path,
        names=tuple(keep),
        columns=cols,
        units={n: units[n] for n in keep},
        n_rows=n_rows,
        last_complete_step=last_k,
        truncated=truncated,
        complete_nbytes=complete_nbytes,
        header=tuple(header[i] for i in (usecols if usecols is not None else range(len(header)))),
    )


def trace_names(path: str | os.PathLike) -> list[str]:
    """The column names (without units) of a trace file's header line."""
    with open(path, "rb") as fh:
        line = fh.readline().decode("utf-8", "replace").lstrip("\ufeff").rstrip("\r\n")
    return [split_header_field(h)[0] for h in line.split(",") if h.strip()]


def read_shadows(path: str | os.PathLike) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """shadow.csv (k, controller, u_...) as {shadow name: (k int64, U float64 rows)}; a last
    line cut by a crash is left out; a missing file is no shadows."""
    try:
        text = open(path, encoding="utf-8").read()
    except FileNotFoundError:
        return {}
    lines = text.split("\n")[1:]
    if not text.endswith("\n"):
        lines = lines[:-1]
    rows: dict[str, list[list[str]]] = {}
    for line in lines:
        if line.strip():
            k, name, *u = line.split(",")
            rows.setdefault(name, []).append([k, *u])
    out = {}
    for name, r in rows.items():
        arr = np.array(r, dtype=np.float64)
        out[name] = (arr[:, 0].astype(np.int64), arr[:, 1:])
    return out
