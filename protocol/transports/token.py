"""Where the shared token comes from: PANTOCOSIM_TOKEN, or the file named by
PANTOCOSIM_TOKEN_FILE (surrounding ASCII whitespace ignored). Never from the command line,
where other users of the machine could read it in the process list. A token file that
others may read is worth a warning: it is the secret."""
from __future__ import annotations

import os
import stat
import sys

from ..auth import strip_token
from ..errors import ConfigError


def _say(text: str) -> None:
    print(f"pantocosim: warning: {text}", file=sys.stderr, flush=True)


def load_token(environ=os.environ, warn=_say) -> bytes | None:
    value = environ.get("PANTOCOSIM_TOKEN")
    path = environ.get("PANTOCOSIM_TOKEN_FILE")
    if value is not None and path is not None:
        raise ConfigError("both PANTOCOSIM_TOKEN and PANTOCOSIM_TOKEN_FILE are set: keep one")
    if path is not None:
        value = _read_token_file(path, warn)
    if value is None:
        return None
    value = strip_token(value)  # ASCII whitespace only (SPEC.md §6.1): what a C client strips too
    if not value:
        raise ConfigError("the token is empty: set PANTOCOSIM_TOKEN (or its file) to a secret string")
    return value.encode("utf-8")


def _read_token_file(path: str, warn) -> str:
    try:
        with open(path, "rb") as f:
            mode = os.fstat(f.fileno()).st_mode
            data = f.read()
    except OSError as e:
        raise ConfigError(f"PANTOCOSIM_TOKEN_FILE={path}: cannot read it ({e.strerror})") from None
    others = [who for who, bit in (("its group", stat.S_IRGRP), ("everyone", stat.S_IROTH)) if mode & bit]
    if others:
        warn(f"the token file PANTOCOSIM_TOKEN_FILE={path} is readable by {' and '.join(others)}; "
             f"anyone who reads it can drive the plant: chmod 600 {path}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"PANTOCOSIM_TOKEN_FILE={path}: not UTF-8 text (byte {e.start}: "
                          f"{data[e.start:e.start + 1]!r}); the token is a text secret, e.g. from "
                          "`python -c 'import secrets; print(secrets.token_urlsafe(32))'`") from None
