"""Who can run code where on Dask (issue 24, finding 12; docs/cluster.md, *Who can run code
where*). Tasks are pickled functions run on the workers and results are pickles the client
loads, so whoever reaches a Dask port can run code in the study's processes: a `dask-local`
cluster takes nobody but its own client and workers (Dask's mutual TLS with a certificate made
for it), and what the docs say about results holds (a worker's result is code run here)."""
from __future__ import annotations

import os

import pytest

from plant_server.cluster.dask_backend import open_dask
from plant_server.cluster.spec import parse_executor

pytestmark = pytest.mark.processes
distributed = pytest.importorskip("distributed")


class _Loaded:
    """A result that runs code where it is unpickled (here: it writes that process's pid)."""

    def __init__(self, path: str):
        self.path = path

    def __reduce__(self):
        return (_record_pid, (self.path,))


def _record_pid(path: str):
    with open(path, "a") as f:
        f.write(f"{os.getpid()}\n")
    return "loaded"


def _returns_code(path: str):
    return _Loaded(path)


@pytest.fixture(scope="module")
def backend():
    b = open_dask(parse_executor("dask-local:1"), retries=0)
    yield b
    b.close(cancel=True)


def test_a_dask_local_cluster_is_tls_on_loopback_and_refuses_strangers(backend):
    address = backend.client.scheduler.address
    assert address.startswith("tls://127.0.0.1:"), address
    assert backend.client.submit(pow, 2, 10).result(timeout=60) == 1024  # its own client is served
    from distributed import Client
    from distributed.security import Security
    plain = address.replace("tls://", "tcp://")
    for how, kw in (("without TLS", {"address": plain}),
                    ("TLS, no certificate", {"address": address}),
                    ("TLS, a certificate of another CA", {"address": address, "security": Security.temporary()})):
        with pytest.raises(Exception) as e:
            stranger = Client(timeout=5, **kw)
            stranger.close()  # (only reached if it was let in)
        assert not isinstance(e.value, AssertionError), how


def test_what_a_worker_returns_is_unpickled_in_the_client(backend, tmp_path):
    """The docs' claim that a worker runs code in the study process through its results."""
    marks = tmp_path / "pids"
    assert backend.client.submit(_returns_code, str(marks), pure=False).result(timeout=60) == "loaded"
    pids = {int(p) for p in marks.read_text().split()}
    assert os.getpid() in pids  # unpickled here, in the client
