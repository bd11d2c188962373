"""A MATLAB-language client nobody here wrote the transport for: examples/matlab/pd_raw_tcp.m
under GNU Octave with instrument-control's tcpclient, against `plant-server run --transport
raw`, real processes and sockets. The truth: the msgpack PD with the same law in memory gives
the same trace, row for row, big- and little-endian; and a script whose byte order is wrong
is stopped by the plant with its byte-order advice. Skipped, saying why, without Octave
(`.ci/run` installs it where apt-get exists)."""
import shutil
import subprocess

import pytest

from plant_server.config.scenario import load_scenario
from plant_server.launch import run_scenario
from tests.plant_server.raw.raw_kit import THESIS, THESIS_SETS, finish, start_plant, wire_order
from tests.kit import ROOT, rows_without_controller

pytestmark = pytest.mark.processes

SCRIPT_DIR = ROOT / "examples" / "matlab"
OCTAVE = shutil.which("octave")


def _instrument_control() -> bool:
    if OCTAVE is None:
        return False
    r = subprocess.run([OCTAVE, "--no-gui", "--quiet", "--no-window-system", "--eval",
                        "pkg load instrument-control; exit(exist('tcpclient') == 0)"],
                       capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    return r.returncode == 0


if OCTAVE is None:
    pytest.skip("octave is not on PATH (apt-get install octave octave-instrument-control; .ci/run does "
                "where apt-get exists)", allow_module_level=True)
if not _instrument_control():
    pytest.skip("octave has no instrument-control package with tcpclient (apt-get install "
                "octave-instrument-control)", allow_module_level=True)


SETS = [*THESIS_SETS, "run.distance=125.0"]  # 1800 steps: Octave's tcpclient takes ms per step


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The msgpack PD in memory with the script's law (pd holding its first head position)."""
    out = tmp_path_factory.mktemp("octave") / "memory"
    sc = load_scenario(THESIS, [*SETS, 'controller.name="pd"', "controller.params.kp=1500.0",
                                "controller.params.kd=120.0", "controller.params.mean_tau=0.0"])
    assert run_scenario(sc, out_dir=out, transport="memory", pin=False, plots=False).ok
    return out, wire_order(out / "trace.csv")


def octave_client(endpoint: str, n_y: int, head: int, frame: int, byte_order: str, cwd) -> subprocess.Popen:
    """The example script as a user runs it: 1-based indices, the scenario's byte order; in `cwd`
    (a killed Octave writes octave-workspace where it runs)."""
    port = int(endpoint.rpartition(":")[2])
    call = (f"pkg load instrument-control; addpath('{SCRIPT_DIR}'); "
            f"pd_raw_tcp('127.0.0.1', {port}, {n_y}, {head + 1}, {frame + 1}, '{byte_order}', 1500, 120);")
    return subprocess.Popen([OCTAVE, "--no-gui", "--quiet", "--no-window-system", "--eval", call],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL,
                            cwd=cwd)


@pytest.mark.parametrize("byte_order", ["big", "little"])
def test_the_octave_script_gives_the_msgpack_trace(tmp_path, reference, byte_order):  
    ref, names = reference
    plant, endpoint = start_plant(THESIS, tmp_path / "raw", [*SETS, f'transport.raw.byte_order="{byte_order}"'])
    octave = octave_client(endpoint, len(names), names.index("z_head"), names.index("vz_frame"),
                           byte_order, tmp_path)
    err = finish(plant, octave, timeout=300)
    out = octave.stdout.read()
    assert plant.returncode == 0, err + octave.stderr.read()
    assert octave.returncode == 0, octave.stderr.read()
    assert rows_without_controller(tmp_path / "raw") == rows_without_controller(ref)
    assert wire_order(tmp_path / "raw" / "trace.csv") == names
    assert f"pd_raw_tcp: {len(rows_without_controller(ref)) - 1} samples, the plant closed the connection" in out


def test_a_script_with_the_wrong_byte_order_is_stopped_by_the_plant(tmp_path, reference):  
    _, names = reference
    plant, endpoint = start_plant(THESIS, tmp_path / "raw", [*SETS, 'transport.raw.byte_order="big"'])
    octave = octave_client(endpoint, len(names), names.index("z_head"), names.index("vz_frame"),
                           "little", tmp_path)
    err = finish(plant, octave, timeout=300)
    assert plant.returncode == 1, err
    assert "Byte order?" in err and "byte_order" in err, err
