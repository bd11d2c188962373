"""FMUs of the shapes other exporters make, built here: Integer and Boolean variables
(pythonfmu), an FMI 3.0 FMU with a fixed internal step coarser than dt (C), and FMUs that
cannot be driven (FMI 1.0, Model Exchange only, Scheduled Execution only). The truths: Python
controllers that do the same arithmetic (slaves/python_twins.py) give the same trace, bit
for bit; a refusal names the FMU and why, once, and leaves nothing extracted."""
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from tests.controller_client.fmu.fmu_kit import SLAVES, build_fmi3, build_fmu  # noqa: E402
from tests.controller_client.fmu.fmu_kit import (GAINS, PYTHON_PD, THESIS, THESIS_SETS,  # noqa: E402
                                                       rows_without_controller, run)
from plant_server.config.errors import ScenarioError  # noqa: E402
from plant_server.config.sets import toml_value  # noqa: E402

pytestmark = pytest.mark.processes

TWINS = SLAVES / "python_twins.py"
SHORT = ["run.distance=125.0"]


@pytest.fixture(scope="module")
def typed(tmp_path_factory):
    return build_fmu(SLAVES / "typed_pd.py", tmp_path_factory.mktemp("typed"))


def test_inputs_no_measurement_feeds_keep_their_start_values_and_the_run_says_so(tmp_path, typed, capfd):
    """mode (Integer, start 1) and enabled (Boolean, start true) are fed by nothing: the PD acts
    only with both at their start values, and then its trace is the Python PD's."""
    python = run(tmp_path, "python", "pd", PYTHON_PD, sets=SHORT)
    fmu = run(tmp_path, "typed", f"fmu:{typed}", GAINS, sets=SHORT)
    assert fmu.ok, fmu.error
    assert rows_without_controller(python.out_dir) == rows_without_controller(fmu.out_dir)
    note = ("FMU TypedPD.fmu: 2 input(s) not fed by the plant; they keep their start values: mode = 1, "
            "enabled = true")
    assert any(n.startswith(note) for n in fmu.summary["notes"]), fmu.summary["notes"]
    err = capfd.readouterr().err
    assert err.count(f"plant-server: note: {note}") == 1, err


def test_an_integer_output_gives_the_control_exactly(tmp_path, typed):
    params = dict(GAINS, outputs={"force_rounded": "force"})
    twin = run(tmp_path, "twin", f"{TWINS}:RoundedPD", GAINS, sets=SHORT)
    fmu = run(tmp_path, "rounded", f"fmu:{typed}", params, sets=SHORT)
    assert twin.ok and fmu.ok, (twin.error, fmu.error)
    rows = rows_without_controller(fmu.out_dir)
    assert rows == rows_without_controller(twin.out_dir)
    header = rows[0].split(",")
    forces = {float(r.split(",")[header.index("u_force [N]")]) for r in rows[1:]}
    assert len(forces) > 3 and all(f == int(f) for f in forces)  # whole newtons, and more than one


def test_a_measurement_mapped_into_an_integer_input_is_refused_by_name(tmp_path, typed):
    with pytest.raises(ScenarioError) as e:
        run(tmp_path, "int-in", f"fmu:{typed}", dict(GAINS, inputs={"mode": "z_head"}), sets=SHORT)
    assert ("controller.name: FMU TypedPD.fmu: inputs maps 'mode' (Integer) to the measurement 'z_head', a "
            "double, which Integer does not hold exactly") in str(e.value)


def test_a_start_value_for_an_input_is_refused_by_the_scenario_check(tmp_path, typed):
    """Parameters set FMU parameters; `mode` is an input: refused before the run."""
    with pytest.raises(ScenarioError, match=r"controller.name: controller 'fmu:.*TypedPD.fmu': FMU TypedPD.fmu: "
                                            r"no parameter 'mode' to set"):
        run(tmp_path, "param", f"fmu:{typed}", dict(GAINS, mode=2), sets=SHORT)


def test_a_fixed_internal_step_coarser_than_dt_runs_as_its_staircase_with_a_warning(tmp_path):
    """fixedInternalStepSize 5 ms at dt = 1 ms: the FMU computes every 5th step and holds;
    the Python PD sampled the same way gives the same trace."""
    fmu = build_fmi3(tmp_path / "fmi3", fixed_internal_step=0.005)
    twin = run(tmp_path, "twin", f"{TWINS}:SampledPD", dict(GAINS, every=5), sets=SHORT)
    fmi3 = run(tmp_path, "coarse", f"fmu:{fmu}", GAINS, sets=SHORT)
    assert twin.ok and fmi3.ok, (twin.error, fmi3.error)
    assert rows_without_controller(twin.out_dir) == rows_without_controller(fmi3.out_dir)
    assert any("FMU PD3.fmu: it steps internally at 0.005 s, coarser than the plant's dt = 0.001 s: what it computes "
               "per internal step changes only every 5 plant steps (a staircase at 200 Hz" in n
               for n in fmi3.summary["notes"])


# --- FMUs that cannot be driven: refused by name, once, nothing left in TMPDIR ---------------
FMI1 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="1.0" modelName="Old" modelIdentifier="Old" guid="{0}" numberOfContinuousStates="0"
  numberOfEventIndicators="0"><ModelVariables/><Implementation><CoSimulation_StandAlone>
  <Capabilities canHandleVariableCommunicationStepSize="true"/></CoSimulation_StandAlone></Implementation>
</fmiModelDescription>"""
ME_ONLY = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Me" guid="{0}"><ModelExchange modelIdentifier="Me"/>
<ModelVariables/><ModelStructure/></fmiModelDescription>"""
SE_ONLY = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Clocked" instantiationToken="{0}">
<ScheduledExecution modelIdentifier="Clocked"/><ModelVariables>
<Float64 name="time" valueReference="0" causality="independent" variability="continuous"/></ModelVariables>
<ModelStructure/></fmiModelDescription>"""
REFUSED = {
    "Old": (FMI1, "FMU Old.fmu is an FMI 1.0 FMU; pantocosim runs FMI 2.0 and 3.0 co-simulation FMUs"),
    "Me": (ME_ONLY, "FMU Me.fmu has no Co-Simulation interface: it offers only Model Exchange"),
    "Clocked": (SE_ONLY, "FMU Clocked.fmu has no Co-Simulation interface: it offers only Scheduled Execution "
                "(model partitions the importer activates by clock)"),
}


def _description_only(dest: Path, name: str) -> Path:
    """An FMU of that name: its model description and a binary that must never be loaded."""
    fmu = dest / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", REFUSED[name][0])
        for plat in ("linux64", "x86_64-linux"):
            z.writestr(f"binaries/{plat}/{name}.so", b"not a library")
    return fmu


def _cli(args, tmp: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, TMPDIR=str(tmp))
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=120, env=env,
                          cwd=cwd, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_an_fmu_that_cannot_be_driven_is_refused_by_the_run_once_with_nothing_left(tmp_path, name):
    fmu = _description_only(tmp_path, name)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    r = _cli(["plant_server", "run", str(THESIS), "--no-plots", "--out", str(tmp_path / "out"),
              *(f"--set={s}" for s in [*THESIS_SETS, *SHORT, f'controller.name="fmu:{fmu}"'])], tmp, tmp_path)
    assert r.returncode == 2, r.stderr
    why = REFUSED[name][1]
    assert r.stderr.count(why) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_controller_client_refuses_it_before_connecting_once(tmp_path, name):
    """Nothing listens at the endpoint: the refusal comes first, as a usage error (exit 2)."""
    fmu = _description_only(tmp_path, name)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    r = _cli(["controller_client", f"fmu:{fmu}", "--endpoint", "tcp://127.0.0.1:9", "--connect-timeout", "1"],
             tmp, tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count(REFUSED[name][1]) == 1 and r.stderr.count("\n") == 1, r.stderr
    assert list(tmp.iterdir()) == []


def test_an_fmu_failure_under_run_over_tcp_is_printed_once(tmp_path):
    """A step that fails in the spawned controller: the plant's console line says it once
    (the controller's ERROR and its log tail are not both appended)."""
    fmu = build_fmu(SLAVES / "renamed_pd.py", tmp_path)
    params = dict(GAINS, fail_at=0.05, inputs={"head_position": "z_head", "frame_velocity": "vz_frame"},
                  outputs={"u": "force"})
    sets = [*THESIS_SETS, *SHORT, f'controller.name="fmu:{fmu}"',
            f"controller.params={toml_value(params)}"]
    r = _cli(["plant_server", "run", str(THESIS), "--no-plots", "--quiet", "--out", str(tmp_path / "out"),
              *(f"--set={s}" for s in sets)], tmp_path, tmp_path)
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("doStep failed at step 50") == 1, r.stderr


def test_an_fmu_as_run_fallback_is_checked_before_the_run(tmp_path):
    """run.fallback is built and run in the plant's process: the scenario check reads its model
    description like any controller's (and loads nothing)."""
    fmu = _description_only(tmp_path, "Old")
    with pytest.raises(ScenarioError) as e:
        run(tmp_path, "fallback", "pd", PYTHON_PD, sets=[*SHORT, 'run.on_controller_loss="fallback"',
                                                        f'run.fallback="fmu:{fmu}"'])
    assert f"run.fallback: controller 'fmu:{fmu}': {REFUSED['Old'][1]}" in str(e.value)
