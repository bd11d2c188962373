"""Writing a results file whole or not at all (run.json, summary.json, exports): a reader (the
report, a study, a crash) never sees half of one, and a name planted in the folder (a symlink at
DIR/trace.mat, say) is replaced, never written through. The one writer of the folder's files
that are not streamed."""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

__all__ = ["replacing", "write_json_atomic", "json_default"]


@contextlib.contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """Yields a fresh temporary path beside `path` (created exclusively, so nothing planted is
    followed); once the block has written it, it is fsynced and renamed over `path`. On an
    error the temporary file goes and `path` is as it was."""
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json_atomic(path: Path, obj: Any, *, allow_nan: bool = True) -> None:
    """`obj` as indented JSON at `path` (replacing). numpy values are written as lists;
    allow_nan=False refuses NaN and infinities (strict JSON)."""
    with replacing(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=2, default=json_default, allow_nan=allow_nan)
        f.write("\n")


def json_default(o):
    """json's `default`: numpy arrays and scalars as plain lists and numbers."""
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
