"""FMU controllers end to end: real FMUs built by pythonfmu, loaded by FMPy, serving a
thesis scenario. The truth: the Python PD with the same gains gives the same trace, bit for bit."""

import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from tests.controller_client.fmu.fmu_kit import (GAINS, PD_SCRIPT, PYTHON_PD, SLAVES, build_fmu,  # noqa: E402
                                                 rows_without_controller, run)
from plant_server.config.errors import ScenarioError  # noqa: E402

pytestmark = pytest.mark.processes

@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmus")
    return {"pd": build_fmu(PD_SCRIPT, d), "renamed": build_fmu(SLAVES / "renamed_pd.py", d)}


def test_pd_fmu_gives_the_python_pd_trace_bit_for_bit(tmp_path, fmus):
    python = run(tmp_path, "python", "pd", PYTHON_PD)
    fmu = run(tmp_path, "fmu", f"fmu:{fmus['pd']}", GAINS)
    assert python.ok and fmu.ok, (python.error, fmu.error)
    a, b = rows_without_controller(python.out_dir), rows_without_controller(fmu.out_dir)
    assert len(a) == len(b) == python.summary["n_steps"] + 1
    assert a == b
    assert fmu.summary["contact_force"] == python.summary["contact_force"]
    # The control really acted (not a trace of zeros on both sides).
    last = (fmu.out_dir / "trace.csv").read_text().splitlines()[-1].split(",")
    header = (fmu.out_dir / "trace.csv").read_text().splitlines()[0].split(",")
    assert float(last[header.index("u_force [N]")]) != 0.0


def test_the_fmu_over_tcp_in_its_own_process_gives_the_same_trace(tmp_path, fmus):
    """controller-client fmu:… as a separate process (the launch spawns it), TCP between."""
    mem = run(tmp_path, "mem", f"fmu:{fmus['pd']}", GAINS, sets=["run.distance=125.0"])
    tcp = run(tmp_path, "tcp", f"fmu:{fmus['pd']}", GAINS, transport="tcp", sets=["run.distance=125.0"])
    assert tcp.ok, tcp.error
    assert tcp.summary["trace_sha256"] == mem.summary["trace_sha256"]


def test_an_explicit_mapping_binds_other_names(tmp_path, fmus):
    params = dict(GAINS, inputs={"head_position": "z_head", "frame_velocity": "vz_frame"},
                  outputs={"u": "force"})
    python = run(tmp_path, "python", "pd", PYTHON_PD, sets=["run.distance=125.0"])
    fmu = run(tmp_path, "renamed", f"fmu:{fmus['renamed']}", params, sets=["run.distance=125.0"])
    assert fmu.ok, fmu.error
    assert rows_without_controller(python.out_dir) == rows_without_controller(fmu.out_dir)


def test_without_a_mapping_the_scenario_check_says_what_to_map(tmp_path, fmus):
    """Its inputs fed by nothing would keep their start values, but no output gives the force:
    refused before the run, naming both."""
    with pytest.raises(ScenarioError) as e:
        run(tmp_path, "unmapped", f"fmu:{fmus['renamed']}", {}, sets=["run.distance=125.0"])
    text = str(e.value)
    assert "controller.name: FMU RenamedPD.fmu: no output gives the control 'force'" in text
    assert 'outputs = {FMU_OUTPUT = "force"}' in text and "its inputs head_position, frame_velocity are fed by nothing" in text
    assert text.count("RenamedPD.fmu") == 1


def test_an_fmu_that_fails_a_step_ends_the_run_naming_the_fmu_and_the_step(tmp_path, fmus):
    params = dict(GAINS, fail_at=0.05, inputs={"head_position": "z_head", "frame_velocity": "vz_frame"},
                  outputs={"u": "force"})
    r = run(tmp_path, "failing", f"fmu:{fmus['renamed']}", params, transport="tcp",
            sets=["run.distance=125.0"])
    assert not r.ok
    assert "FMU RenamedPD.fmu: doStep failed at step 50" in r.error, r.error
    assert r.summary["steps"] == 50


def test_an_fmi3_fmu_gives_the_python_pd_trace_bit_for_bit(tmp_path):
    """FMI 3.0 through FMPy's FMU3Slave: the PD in C (fmi3/pd_fmi3.c, no fused multiply-add),
    with a fixed internal step that divides dt."""
    from tests.controller_client.fmu.fmu_kit import build_fmi3
    fmu = build_fmi3(tmp_path / "fmi3", fixed_internal_step=0.0005)
    sets = ["run.distance=125.0"]
    python = run(tmp_path, "python", "pd", PYTHON_PD, sets=sets)
    fmi3 = run(tmp_path, "fmi3", f"fmu:{fmu}", GAINS, sets=sets)
    assert fmi3.ok, fmi3.error
    assert rows_without_controller(python.out_dir) == rows_without_controller(fmi3.out_dir)


def test_an_fmu_whose_steps_cannot_land_on_dt_is_refused_with_a_dt_that_works(tmp_path):
    """A fixed internal step of 0.4 ms meets dt = 1 ms nowhere: refused by the scenario check,
    with a run.dt the check accepts; with that dt (0.8 ms, two internal steps) it runs and
    gives the Python PD's trace at that dt."""
    from tests.controller_client.fmu.fmu_kit import build_fmi3
    fmu = build_fmi3(tmp_path / "fmi3", fixed_internal_step=0.0004)
    with pytest.raises(ScenarioError) as e:
        run(tmp_path, "off-grid", f"fmu:{fmu}", GAINS, sets=["run.distance=125.0"])
    assert ("FMU PD3.fmu: it steps internally at 0.0004 s, and the plant's dt = 0.001 s is neither a whole "
            "multiple nor a whole fraction") in str(e.value)
    assert "set run.dt = 0.0008 s" in str(e.value)
    sets = ["run.distance=125.0", "run.dt=0.0008"]
    python = run(tmp_path, "python", "pd", PYTHON_PD, sets=sets)
    fmi3 = run(tmp_path, "advised", f"fmu:{fmu}", GAINS, sets=sets)
    assert fmi3.ok, fmi3.error
    assert fmi3.summary["n_steps"] == python.summary["n_steps"] > 0
    assert rows_without_controller(python.out_dir) == rows_without_controller(fmi3.out_dir)
