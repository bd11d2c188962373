"""The Zenoh config of one side (defaults, or a JSON5 file), the process-wide runtime
settings, the user dictionary a listener checks logins against, and the small helpers
around them. Part of the zenoh transport (the package docstring describes the protocol)."""
from __future__ import annotations

import os
import re
import socket
from pathlib import Path

from protocol.errors import ConfigError
from protocol.transports.zenoh.keys import zenoh_login

# Every runtime task on one app worker thread: fewer threads to hand a message between on
# one CPU. Measured (docs/zenoh.md) against the notes' "(rx: (worker_threads: 1), acc:
# (handover: app), net: (handover: app))": raw ping-pong p50 39 vs 50 µs, lockstep p50 102
# vs 111 µs and +11 % steps/s. Read by zenoh once per process, when the first session
# opens; an explicit ZENOH_RUNTIME wins.
LOW_LATENCY_RUNTIME = ("(app: (worker_threads: 1), rx: (handover: app), tx: (handover: app), "
                       "acc: (handover: app), net: (handover: app))")
NOTES_RUNTIME = "(rx: (worker_threads: 1), acc: (handover: app), net: (handover: app))"

# Zenoh reads each message into a buffer from a pool of rx/buffer_size // batch_size buffers:
# by default one 64 KiB buffer, which the sample we are still reading holds, so the next
# message often gets a fresh, zeroed one (a 64 KiB memset on the receive thread, 3 % of its
# CPU in `perf`, docs/zenoh.md). Four buffers: none is zeroed after the first ones.
RX_BUFFERS = 4
# Performance settings of the built-in config that an experiment may change by
# $PANTOCOSIM_ZENOH_TUNING (a JSON object, key -> value) without losing the built-in
# security: only these subtrees, never endpoints, scouting or authentication.
TUNING_ENV = "PANTOCOSIM_ZENOH_TUNING"
TUNABLE = ("transport/link/tx/", "transport/link/rx/", "transport/shared_memory/",
           "transport/unicast/lowlatency", "transport/unicast/qos/")

CONFIG_ENV = "PANTOCOSIM_ZENOH_CONFIG"  # default for zenoh_config=, inherited by spawned controllers
# "0": a client with a token presents no Zenoh login (for a plant without a token: Zenoh
# refuses a login that the listener does not ask for). `plant-server run` sets it for the
# controllers it starts when the plant itself has no token.
ZENOH_LOGIN_ENV = "PANTOCOSIM_ZENOH_LOGIN"

_zenoh = None


def zenoh_api():
    """Import zenoh lazily (tcp and memory runs never pay for it)."""
    global _zenoh
    if _zenoh is None:
        try:
            import zenoh
        except ImportError as e:  # pragma: no cover - it is a hard dependency
            raise ConfigError(f"the zenoh transport needs eclipse-zenoh 1.x: pip install eclipse-zenoh ({e})") from None
        _zenoh = zenoh
    return _zenoh


def locator(host: str, port: int) -> str:
    return f"tcp/[{host}]:{port}" if ":" in host else f"tcp/{host}:{port}"


def free_port(host: str) -> int:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def make_config(*, listen: list[str] | None = None, connect: list[str] | None = None,
                config_file: str | Path | None = None, low_latency: bool = True,
                login: tuple[str, str] | None = None, users: str | None = None):
    """The Zenoh config of one side. Without a file: peer mode, no scouting, exactly the
    given listen/connect locators, the low-latency transport, and Zenoh's user/password
    authentication when given: `login` (user, password) to present, `users` the dictionary
    file a listener checks them against. With a file: the file as written (its own
    authentication, TLS...), plus our locator where the file names none for that side."""
    z = zenoh_api()
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"zenoh config {path}: no such file")
        try:
            conf = z.Config.from_file(str(path))
        except Exception as e:  # zenoh.ZError with the parser's message
            raise ConfigError(f"zenoh config {path}: {tidy_error(e)}") from None
        if listen is not None and isinstance(_get(conf, "listen/endpoints"), dict):  # unset: per-mode defaults
            _set(conf, "listen/endpoints", listen)
        if connect is not None:
            mine = _get(conf, "connect/endpoints")
            if isinstance(mine, dict):  # a map per mode: the entry of the session's mode counts
                mine = mine.get(_get(conf, "mode") or "peer")
            if not mine:
                _set(conf, "connect/endpoints", connect)
        return conf
    if "ZENOH_RUNTIME" not in os.environ:
        os.environ["ZENOH_RUNTIME"] = LOW_LATENCY_RUNTIME
    conf = z.Config()
    _set(conf, "mode", "peer")
    _set(conf, "scouting/multicast/enabled", False)  # default on: UDP 224.0.0.224:7446
    _set(conf, "scouting/gossip/enabled", False)
    _set(conf, "listen/endpoints", listen or [])     # default for a peer: tcp/[::]:0, every interface
    _set(conf, "connect/endpoints", connect or [])
    # A controller started before its plant: retry the link quickly (default: 1 s, growing).
    _set(conf, "connect/retry", {"period_init_ms": 20, "period_max_ms": 250, "period_increase_factor": 1.5})
    # open() would wait for the peer's declarations, and stalled 0.5 s in ~1 of 5 opens doing
    # so; the announce loop of connect() already waits for exactly what it needs.
    _set(conf, "open/return_conditions/declares", False)
    if low_latency:
        _set(conf, "transport/unicast/lowlatency", True)
        _set(conf, "transport/unicast/qos/enabled", False)  # open() fails with both on
    _set(conf, "transport/link/rx/buffer_size", RX_BUFFERS * _get(conf, "transport/link/tx/batch_size"))
    # Nothing here sends shared-memory buffers; off, Zenoh neither sets up nor checks for them.
    _set(conf, "transport/shared_memory/enabled", False)
    _tune(conf)
    if login is not None:
        _set(conf, "transport/auth/usrpwd/user", login[0])
        _set(conf, "transport/auth/usrpwd/password", login[1])
    if users is not None:
        _set(conf, "transport/auth/usrpwd/dictionary_file", str(users))
    return conf


def _tune(conf) -> None:
    """Apply $PANTOCOSIM_ZENOH_TUNING to the built-in config (bench/zenoh_lockstep.py's rows)."""
    import json
    text = os.environ.get(TUNING_ENV)
    if not text:
        return
    try:
        tuning = json.loads(text)
    except ValueError as e:
        raise ConfigError(f"${TUNING_ENV} is not JSON ({e}); give an object such as "
                          '{"transport/link/rx/buffer_size": 65535}') from None
    if not isinstance(tuning, dict):
        raise ConfigError(f"${TUNING_ENV} must be a JSON object of zenoh config key -> value, got {text!r}")
    for key, value in tuning.items():
        if not key.startswith(TUNABLE):
            raise ConfigError(f"${TUNING_ENV}: {key!r} is not a performance setting; only keys under "
                              f"{', '.join(TUNABLE)} may be changed (use a zenoh config file for the rest)")
        try:
            _set(conf, key, value)
        except Exception as e:
            raise ConfigError(f"${TUNING_ENV}: {key} = {value!r}: {tidy_error(e)}") from None


def users_file(tokens) -> tuple:
    """(its private directory, path): Zenoh's user/password dictionary of the logins the
    tokens give (keys.zenoh_login), readable by us only; remove it once the session is open."""
    import tempfile
    folder = tempfile.TemporaryDirectory(prefix="pantocosim-zenoh-")  # mode 0700
    path = Path(folder.name) / "users.txt"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.writelines(f"{user}:{password}\n" for user, password in map(zenoh_login, tokens))
    return folder, path


_MODES = ("router", "peer", "client")


def link_targets(conf, source=None) -> tuple[list[str], list[str]]:
    """(where the session listens, where it links out to) as Zenoh locators, read from the
    config in every form Zenoh accepts: a list, or a map per mode (`{peer: [...], ...}`,
    the entry of the session's mode counts). Multicast scouting links to whoever answers on
    the network, so it appears as its group address (`udp/224.0.0.224:7446`). Anything else
    is refused: a link target that cannot be read cannot be checked."""
    where = f"zenoh config {source}" if source else "the zenoh config"
    mode = _get(conf, "mode") or "peer"
    if mode not in _MODES:
        raise ConfigError(f"{where}: mode {mode!r} is not one of {', '.join(_MODES)}")

    def endpoints(key: str) -> list[str]:
        value = _get(conf, key)
        if isinstance(value, dict):
            unknown = sorted(set(value) - set(_MODES))
            if unknown:
                raise ConfigError(f"{where}: {key} has entries {unknown} besides the modes {list(_MODES)}")
            value = value.get(mode, [])
        if value is None:
            value = []
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise ConfigError(f"{where}: {key} must be a list of locators (or a map of such lists per mode), "
                              f"got {value!r}")
        return value
    listens, connects = endpoints("listen/endpoints"), endpoints("connect/endpoints")
    if _get(conf, "scouting/multicast/enabled") is not False:
        group = _get(conf, "scouting/multicast/address") or "224.0.0.224:7446"
        connects = connects + [f"udp/{group}"]
    return listens, connects


def tidy_error(e: Exception) -> str:
    """A zenoh error without the Rust source locations it carries."""
    return re.sub(r"\s+at /\S+?\.rs:\d+\.?", "", str(e)).strip()


def _get(conf, key):
    import json
    try:
        return json.loads(conf.get_json(key))
    except Exception:
        return None


def _set(conf, key, value) -> None:
    import json
    conf.insert_json5(key, json.dumps(value))
