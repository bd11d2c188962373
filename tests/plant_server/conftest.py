"""Fixtures shared by the tests of several folders under tests/plant_server/."""
import pytest

from tests.plant_server.studies.study_kit import ci_study


@pytest.fixture(scope="package")
def ci_study_run(tmp_path_factory):
    """The CI study, run once (a dozen plant and controller processes): the study tests check
    its table, the Dask tests compare theirs with it (study_kit.py)."""
    return ci_study(tmp_path_factory.mktemp("study"))
