"""A controller written from SPEC.md alone (tests/protocol/spec_client.py: a socket and msgpack,
none of our code) joins a channel group of a grouped plant over real TCP, as its own process,
next to the product's controller-client for the other group; and gets REJECT `group` where
its HELLO does not fit. The trace it makes is the one the product's client makes."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from two_mass_springs import TwoMassSprings

from plant_server.api import serve_plant
from tests.kit import EXAMPLE, spawn_controller

pytestmark = pytest.mark.processes

CLIENT = Path(__file__).with_name("spec_client.py")
N = 800


def spec_client(address: str, name: str, group: str, gain: float) -> subprocess.Popen:
    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    return subprocess.Popen([sys.executable, str(CLIENT), host, port, name, group, str(gain)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run(out, start) -> dict:
    return serve_plant(TwoMassSprings(), n_steps=N, endpoint="tcp://127.0.0.1:0", per_group=True, out_dir=out,
                       connect_timeout=60.0, on_listening=start)


def test_a_controller_from_the_spec_alone_joins_a_group(tmp_path):
    procs = []

    def start(a):
        procs.append(spawn_controller(f"{EXAMPLE}:PDController", a, "--name", "pd", "--group", "lead"))
        procs.append(spec_client(a, "spec", "trail", 100.0))
        procs.append(spec_client(a, "v1", "-", 100.0))  # no group: refused on a run of one controller per group
    run(tmp_path / "spec", start)
    outs = [p.communicate(timeout=60) for p in procs]
    assert procs[0].returncode == 0, outs[0][1]
    assert procs[1].returncode == 0 and f"answered {N} group trail" in outs[1][0], outs[1]
    assert "rejected group:" in outs[2][0] and "--group" in outs[2][0], outs[2]

    ref = []  # the same run with the product's client in the trail group (u = -100 x, as kp=100, kd=0)
    run(tmp_path / "ref", lambda a: ref.extend(
        [spawn_controller(f"{EXAMPLE}:PDController", a, "--name", "pd", "--group", "lead"),
         spawn_controller(f"{EXAMPLE}:PDController", a, "--name", "spec", "--group", "trail",
                          "--set", "kp=100.0", "--set", "kd=0.0")]))
    for p in ref:
        p.communicate(timeout=60)
    assert (tmp_path / "spec" / "trace.csv").read_text() == (tmp_path / "ref" / "trace.csv").read_text()


def test_a_v1_controller_from_the_spec_that_knows_no_groups_runs_a_single_plant(tmp_path):
    """The same client sends the v1 HELLO (no `group`): a plant without groups takes it, and
    its WELCOME has no revision-19 keys (the client reads `group` as absent)."""
    from mass_spring import MassSpring
    procs = []
    serve_plant(MassSpring(), n_steps=N, endpoint="tcp://127.0.0.1:0", out_dir=tmp_path / "v1",
                connect_timeout=60.0, on_listening=lambda a: procs.append(spec_client(a, "v1", "-", 100.0)))
    out, err = procs[0].communicate(timeout=60)
    assert procs[0].returncode == 0 and f"answered {N} group None" in out, (out, err)
