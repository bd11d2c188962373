"""The FMI community's Reference FMUs (modelica/Reference-FMUs), an exporter nobody here wrote.

They are on no package registry (FMPy's wheel ships none): build them from their source with
CMake (docs/fmu.md, "The Reference FMUs") and point PANTOCOSIM_REFERENCE_FMUS at the folder
that holds the built .fmu files (any depth: the FMI version is read from each). Without it
this file skips, saying so. The truths: Feedthrough's Float64 feed-through gives the trace of
a Python feed-through, bit for bit, with its Int32/Boolean/String/... inputs left at their
start values; its FMI 3.0 build (fixedInternalStepSize 0.1 s) runs with the staircase
warning; FMI 1.0 builds and Clocks (Scheduled Execution) are refused by name."""
import os
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from tests.controller_client.fmu.fmu_kit import SLAVES  # noqa: E402
from tests.controller_client.fmu.fmu_kit import rows_without_controller, run  # noqa: E402
from plant_server.config.errors import ScenarioError  # noqa: E402

pytestmark = pytest.mark.processes

FOLDER = os.environ.get("PANTOCOSIM_REFERENCE_FMUS")
if not FOLDER or not Path(FOLDER).is_dir():
    pytest.skip("the Reference FMUs are on no package registry: build them (docs/fmu.md) and set "
                "PANTOCOSIM_REFERENCE_FMUS to their folder", allow_module_level=True)


def _by_version(name: str) -> dict[str, Path]:
    import fmpy
    found = {}
    for p in sorted(Path(FOLDER).rglob(f"{name}.fmu")):
        found.setdefault(str(fmpy.read_model_description(str(p), validate=False).fmiVersion)[0], p)
    return found


FEEDTHROUGH = _by_version("Feedthrough")
SHORT = ["run.distance=125.0"]
MAP = {"inputs": {"Float64_continuous_input": "z_head"}, "outputs": {"Float64_continuous_output": "force"}}


@pytest.mark.parametrize("version", ["2", "3"])
def test_feedthrough_gives_the_python_feed_through_trace(tmp_path, version):
    if version not in FEEDTHROUGH:
        pytest.skip(f"no FMI {version} Feedthrough.fmu under {FOLDER}")
    python = run(tmp_path, "python", f"{SLAVES / 'python_twins.py'}:FeedThrough", {"signal": "z_head"}, sets=SHORT)
    fmu = run(tmp_path, "ref", f"fmu:{FEEDTHROUGH[version]}", MAP, sets=SHORT)
    assert python.ok and fmu.ok, (python.error, fmu.error)
    assert rows_without_controller(python.out_dir) == rows_without_controller(fmu.out_dir)
    notes = " ".join(fmu.summary["notes"])
    assert "they keep their start values: " in notes and "Int32_input = 0" in notes and "Boolean_input = false" in notes
    if version == "3":
        assert ("it steps internally at 0.1 s, coarser than the plant's dt = 0.001 s: what it computes per "
                "internal step changes only every 100 plant steps") in notes


def test_an_fmi1_build_is_refused_by_name(tmp_path):
    if "1" not in FEEDTHROUGH:
        pytest.skip(f"no FMI 1.0 Feedthrough.fmu under {FOLDER} (Reference-FMUs up to v0.0.39 build FMI 1.0)")
    with pytest.raises(ScenarioError, match="FMU Feedthrough.fmu is an FMI 1.0 FMU; pantocosim runs FMI 2.0 and 3.0"):
        run(tmp_path, "fmi1", f"fmu:{FEEDTHROUGH['1']}", MAP, sets=SHORT)


def test_clocks_scheduled_execution_is_refused_by_name(tmp_path):
    clocks = _by_version("Clocks").get("3")
    if clocks is None:
        pytest.skip(f"no FMI 3.0 Clocks.fmu under {FOLDER}")
    with pytest.raises(ScenarioError, match="FMU Clocks.fmu has no Co-Simulation interface: it offers only Scheduled "
                                            "Execution"):
        run(tmp_path, "clocks", f"fmu:{clocks}", {}, sets=SHORT)
