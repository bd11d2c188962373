"""The Zenoh transport with the user's own JSON5 config files: used on both sides, named by
the environment, clear errors for a missing or broken file, user/password authentication,
and a run through a Zenoh router."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from protocol import errors as E
from protocol.transports import connect, listen
from protocol.transports.zenoh.config import CONFIG_ENV, RX_BUFFERS, TUNING_ENV, free_port, make_config
from tests.protocol.transports.zenoh_kit import BASE, LISTEN, ROUTER, my_sockets, pair

pytestmark = pytest.mark.processes


def write_config(path: Path, zid: str, *, lowlatency: bool = False) -> Path:
    low, qos = str(lowlatency).lower(), str(not lowlatency).lower()
    path.write_text(f"""{{
  // a user's file: its own id, Zenoh's default transport (no low latency)
  id: "{zid}",
  mode: "peer",
  scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},
  listen: {{ endpoints: {{ peer: [] }} }},
  transport: {{ unicast: {{ lowlatency: {low}, qos: {{ enabled: {qos} }} }} }},
}}
""")
    return path


def test_a_user_config_file_is_used_on_both_sides(tmp_path):
    a, b = write_config(tmp_path / "plant.json5", "a1a1a1a1a1a1a1a1"), write_config(tmp_path / "ctl.json5", "b2b2b2b2")
    lst, s, c = pair(listen={"zenoh_config": str(a)}, connect={"zenoh_config": b})
    try:
        assert lst.session.zid == "a1a1a1a1a1a1a1a1" and c.session.zid == "b2b2b2b2"
        payload = os.urandom(200_000)
        c.send(payload)
        assert s.recv(5.0) == payload
    finally:
        c.close()
        s.close()
        lst.close()


def test_the_environment_names_the_default_config_file(tmp_path, monkeypatch):
    monkeypatch.setenv(CONFIG_ENV, str(write_config(tmp_path / "env.json5", "c3c3c3c3")))
    lst = listen("zenoh://127.0.0.1:0")
    try:
        assert lst.session.zid == "c3c3c3c3"
    finally:
        lst.close()


def test_a_missing_or_broken_config_file_is_a_config_error(tmp_path):
    with pytest.raises(E.ConfigError, match="no such file"):
        listen("zenoh://127.0.0.1:0", zenoh_config=tmp_path / "nope.json5")
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: 'peer', listen: ")
    with pytest.raises(E.ConfigError, match="bad.json5"):
        connect("zenoh://127.0.0.1:7447", 1.0, zenoh_config=bad)




def _value(conf, key):
    import json
    return json.loads(conf.get_json(key))


def test_the_built_in_config_reads_into_a_pool_of_buffers_without_shared_memory(monkeypatch):
    monkeypatch.delenv(TUNING_ENV, raising=False)
    conf = make_config(listen=["tcp/127.0.0.1:7447"])
    # Zenoh's pool holds rx/buffer_size // batch_size buffers: its default is one
    assert _value(conf, "transport/link/rx/buffer_size") == RX_BUFFERS * _value(conf, "transport/link/tx/batch_size")
    assert RX_BUFFERS > 1
    assert _value(conf, "transport/shared_memory/enabled") is False
    assert _value(conf, "transport/unicast/lowlatency") is True


def test_tuning_changes_performance_settings_of_the_built_in_config_only(monkeypatch):
    monkeypatch.setenv(TUNING_ENV, '{"transport/link/rx/buffer_size": 65535, "transport/shared_memory/enabled": true}')
    conf = make_config(listen=["tcp/127.0.0.1:7447"], login=("u", "p"))
    assert _value(conf, "transport/link/rx/buffer_size") == 65535
    assert _value(conf, "transport/shared_memory/enabled") is True
    assert _value(conf, "transport/auth/usrpwd/user") == "u"  # the security stays
    lst, s, c = pair()  # a tuned pair still talks
    try:
        c.send(b"tuned")
        assert s.recv(5.0) == b"tuned"
    finally:
        for end in (c, s, lst):
            end.close()
    for bad, words in (('{"connect/endpoints": ["tcp/10.0.0.1:7447"]}', "'connect/endpoints' is not a performance setting"),
                       ('{"transport/auth/usrpwd/user": "x"}', "only keys under transport/link/tx/"),
                       ("[1, 2]", "must be a JSON object"),
                       ("{transport: 1", "is not JSON"),
                       ('{"transport/link/rx/buffer_size": "big"}', "transport/link/rx/buffer_size = 'big'")):
        monkeypatch.setenv(TUNING_ENV, bad)
        with pytest.raises(E.ConfigError, match=re.escape(words)):
            listen("zenoh://127.0.0.1:0")


def test_user_and_password_from_the_config_files(tmp_path):
    (tmp_path / "users.txt").write_text("ctl:secret\n")
    plant = tmp_path / "plant.json5"
    users = tmp_path / "users.txt"
    plant.write_text(f'{{ {BASE}, transport: {{ auth: {{ usrpwd: {{ dictionary_file: "{users}" }} }} }} }}')
    good, bad = tmp_path / "good.json5", tmp_path / "bad.json5"
    for path, pw in ((good, "secret"), (bad, "wrong")):
        path.write_text(f'{{ {BASE}, listen: {{ endpoints: [] }}, '
                        f'transport: {{ auth: {{ usrpwd: {{ user: "ctl", password: "{pw}" }} }} }} }}')
    lst = listen("zenoh://127.0.0.1:0", zenoh_config=plant)
    try:
        for cfg in (bad, None):  # a wrong password, and none at all
            with pytest.raises(E.ConnectError, match="no zenoh link came up"):
                connect(lst.address, 1.0, zenoh_config=cfg)
        box: dict = {}
        t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
        t.start()
        c = connect(lst.address, 10.0, zenoh_config=good)
        t.join(10.0)
        c.send(b"authenticated")
        assert box["s"].recv(5.0) == b"authenticated"
        c.close()
        box["s"].close()
    finally:
        lst.close()


def test_through_a_zenoh_router_with_config_files(tmp_path):
    """Plant and controller both reach a router; neither listens. (The router is a Python
    process in router mode standing in for zenohd, with Zenoh's default runtime.)"""
    port = free_port("127.0.0.1")
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    router = subprocess.Popen([sys.executable, "-c", ROUTER, str(port)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, env=env)
    plant, ctl = tmp_path / "plant.json5", tmp_path / "ctl.json5"
    plant.write_text(f'{{ {BASE}, listen: {{ endpoints: [] }}, connect: {{ endpoints: ["tcp/127.0.0.1:{port}"] }} }}')
    ctl.write_text('{ mode: "client", scouting: { multicast: { enabled: false } } }')
    lst = None
    try:
        assert router.stdout.readline().strip() == "router up"
        before = my_sockets()
        lst = listen(f"zenoh://127.0.0.1:{port}", zenoh_config=plant)
        assert lst.prefix == f"pantocosim/{port}" and lst.locators == []  # the plant listens nowhere
        box: dict = {}
        t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
        t.start()
        c = connect(f"zenoh://127.0.0.1:{port}", 10.0, zenoh_config=ctl)
        t.join(10.0)
        s = box["s"]
        now = my_sockets()
        new = {p: sorted(set(now.get(p, [])) - set(before.get(p, []))) for p in now}
        assert not [a for p in ("tcp", "tcp6") for a, st in new.get(p, []) if st == LISTEN], new
        c.send(b"via the router")
        assert s.recv(5.0) == b"via the router"
        s.send(b"r" * 200_000)
        assert c.recv(5.0) == b"r" * 200_000
        c.session.z.close()  # the controller's session dies: the plant sees it through the router
        with pytest.raises(E.PeerClosed):
            s.recv(5.0)
        c.close()
        s.close()
    finally:
        if lst is not None:
            lst.close()
        router.stdin.close()
        router.wait(10)
