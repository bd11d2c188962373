"""Fixtures of the cluster tests: a real Dask LocalCluster for a module's tests."""
import pytest

from tests.plant_server.cluster.cluster_kit import ALLOWED_FAILURES


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """(cluster, client, 'dask://HOST:PORT') of a LocalCluster(processes=True, n_workers=2), its
    workers' scratch space in a folder of the test run's."""
    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                           scheduler_kwargs={"allowed_failures": ALLOWED_FAILURES},
                           local_directory=tmp_path_factory.mktemp("dask"))
    client = Client(cluster)
    yield cluster, client, cluster.scheduler_address.replace("tcp://", "dask://")
    client.close()
    cluster.close()
