"""Where the shared token comes from: PANTOCOSIM_TOKEN, or the file named by
PANTOCOSIM_TOKEN_FILE (surrounding whitespace ignored). Never from the command line,
where other users of the machine could read it in the process list."""
from __future__ import annotations

import os

from ..errors import ConfigError


def load_token(environ=os.environ) -> bytes | None:
    value = environ.get("PANTOCOSIM_TOKEN")
    path = environ.get("PANTOCOSIM_TOKEN_FILE")
    if value is not None and path is not None:
        raise ConfigError("both PANTOCOSIM_TOKEN and PANTOCOSIM_TOKEN_FILE are set: keep one")
    if path is not None:
        try:
            with open(path, "rb") as f:
                value = f.read().decode("utf-8")
        except OSError as e:
            raise ConfigError(f"PANTOCOSIM_TOKEN_FILE={path}: cannot read it ({e.strerror})") from None
    if value is None:
        return None
    value = value.strip()
    if not value:
        raise ConfigError("the token is empty: set PANTOCOSIM_TOKEN (or its file) to a secret string")
    return value.encode("utf-8")
