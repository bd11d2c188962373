"""Reading a scenario or study file: its TOML as a dict, or one ScenarioError that says why not."""
from __future__ import annotations

import tomllib
from pathlib import Path

from plant_server.config.errors import ScenarioError

__all__ = ["read_toml"]


def read_toml(path: str | Path) -> dict:
    """The file's table. A file that cannot be read, is not TOML, or nests its arrays deeper than
    the reader's recursion allows (tomllib recurses per level: ~1,000 levels in a row) is a
    ScenarioError naming the file, never a traceback."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(str(path), [f"cannot read the file: {e.strerror}"]) from None
    except UnicodeDecodeError as e:
        raise ScenarioError(str(path), [f"not UTF-8 text (byte {e.start}): a scenario is a TOML text file"]) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(str(path), [f"not valid TOML: {e}"]) from None
    except RecursionError:
        raise ScenarioError(str(path), ["arrays or inline tables nested too deep to read (a scenario's "
                                        "values nest a few levels at most): flatten them"]) from None
