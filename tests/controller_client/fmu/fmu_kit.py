"""Building real FMUs for the tests with pythonfmu (offline: it zips the script with the
pythonfmu wrapper library that its wheel ships)."""
from pathlib import Path

from tests.kit import ROOT, THESIS, THESIS_SETS, rows_without_controller  # noqa: F401 (the FMU tests' own)

GAINS = {"kp": 1500.0, "kd": 120.0}
# The FMU PD holds the first head position as its reference; the Python pd does so with mean_tau = 0.
PYTHON_PD = {**GAINS, "mean_tau": 0.0}

SLAVES = Path(__file__).resolve().parent / "slaves"
PD_SCRIPT = ROOT / "examples" / "fmu" / "pd_fmu.py"


def build_fmu(script: Path, dest: Path) -> Path:
    from pythonfmu.builder import FmuBuilder
    return Path(FmuBuilder.build_FMU(script, dest=dest))


FMI3 = Path(__file__).resolve().parent / "fmi3"
IMPLEMENTED = ("fmi3GetVersion", "fmi3InstantiateCoSimulation", "fmi3FreeInstance", "fmi3EnterInitializationMode",
               "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset", "fmi3SetFloat64", "fmi3GetFloat64",
               "fmi3DoStep")


def build_fmi3(dest: Path, fixed_internal_step: float | None = None, name: str = "PD3") -> Path:
    """The FMI 3.0 PD (fmi3/pd_fmi3.c) compiled with the C compiler and zipped as an FMU. FMPy
    binds every FMI 3.0 function of its FMU3Slave: those a run never calls are stubs."""
    import shutil
    import subprocess
    import zipfile

    from fmpy.fmi3 import FMU3Slave
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        import pytest
        pytest.skip("no C compiler to build the FMI 3.0 test FMU")
    work = dest / f"{name}-src"
    work.mkdir(parents=True, exist_ok=True)
    stubs = "".join(f"int {n}(void) {{ return 3; }}\n" for n in dir(FMU3Slave)
                    if n.startswith("fmi3") and n not in IMPLEMENTED)
    (work / "pd.c").write_text((FMI3 / "pd_fmi3.c").read_text() + "\n/* stubs */\n" + stubs)
    lib = work / "PD3.so"
    fixed = [f"-DFIXED_STEP={fixed_internal_step!r}"] if fixed_internal_step else []
    subprocess.run([cc, "-shared", "-fPIC", "-O2", "-ffp-contract=off", *fixed, "-o", str(lib), str(work / "pd.c")],
                   check=True, capture_output=True)
    step = f' fixedInternalStepSize="{fixed_internal_step!r}"' if fixed_internal_step else ""
    md = (FMI3 / "modelDescription.xml").read_text().replace("FIXED_STEP", step)
    fmu = dest / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", md)
        z.write(lib, "binaries/x86_64-linux/PD3.so")
    return fmu


def run(tmp_path, name, spec, params, transport="memory", sets=()):
    """The short thesis case with controller `spec` and its params, run in this process."""
    from plant_server.config.scenario import load_scenario
    from plant_server.config.sets import toml_value
    from plant_server.launch import run_scenario
    sc = load_scenario(THESIS, [*THESIS_SETS, f'controller.name="{spec}"', *sets,
                                *(f"controller.params.{k}={toml_value(v)}" for k, v in params.items())])
    return run_scenario(sc, out_dir=tmp_path / name, transport=transport, plots=False, pin=False)
