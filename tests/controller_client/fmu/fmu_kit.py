"""Building real FMUs for the tests with pythonfmu (offline: it zips the script with the
pythonfmu wrapper library that its wheel ships)."""
from pathlib import Path

from conftest import ROOT

SLAVES = Path(__file__).resolve().parent / "slaves"
PD_SCRIPT = ROOT / "examples" / "fmu" / "pd_fmu.py"


def build_fmu(script: Path, dest: Path) -> Path:
    from pythonfmu.builder import FmuBuilder
    return Path(FmuBuilder.build_FMU(script, dest=dest))
