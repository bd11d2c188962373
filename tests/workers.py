"""The suite on pytest-xdist workers: a pytest plugin (tests/conftest.py registers it).

pyproject's addopts run the tests on two worker processes (`-n 2 --dist loadgroup`). A test is
sent to whichever worker is free, except that the tests of a module that share an expensive
module- or class-scoped fixture (a CI study, a plant serving for the whole module, a Dask
cluster) go to one worker together: else each worker would build that fixture once more. That
is read from the fixtures themselves, so a new module fixture needs no list kept by hand. A
package-scoped fixture (the CI study that the study tests and the Dask tests compare with) takes
every test that uses it to one worker, and with them the other tests of their modules that
share a module fixture.

Under xdist, the `slow` tests are handed out first: the longest pieces of work then run while
the short ones fill in around them, and the run does not end on one worker finishing a long
test alone. Without xdist (`-n 0`, or `-p no:xdist`) the order is the files' own."""
from __future__ import annotations

import pytest

SHARED_SCOPES = {"module", "class", "package"}


def shared_fixture_scope(item) -> str | None:
    """The module (or package) whose shared fixture this test uses, or None; a package's when
    the test uses one of each (the package fixture spans several modules: it is the wider)."""
    info = getattr(item, "_fixtureinfo", None)
    module = None
    for defs in getattr(info, "name2fixturedefs", {}).values():
        for fixturedef in defs:
            if fixturedef.scope == "package":
                return fixturedef.baseid or item.nodeid.split("::")[0]
            if fixturedef.scope in SHARED_SCOPES:
                module = item.nodeid.split("::")[0]
    return module


def shared_groups(items) -> dict:
    """item -> its group: shared_fixture_scope, and a module that has a test in a package's
    group sends its other module-fixture tests there too (else that module fixture would be
    built on the package group's worker and once more on the other)."""
    groups = {item: shared_fixture_scope(item) for item in items}
    widened = {item.nodeid.split("::")[0]: g for item, g in groups.items()
               if g is not None and g != item.nodeid.split("::")[0]}
    return {item: widened.get(g, g) for item, g in groups.items()}


def _under_xdist(config) -> bool:
    return bool(getattr(config.option, "numprocesses", None)) or hasattr(config, "workerinput")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    if not _under_xdist(config):
        return
    for item, group in shared_groups(items).items():
        if group is not None and not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(group))
    # slow first; a stable sort keeps each module's tests in their order (its fixture is set up once)
    slow_modules = {i.nodeid.split("::")[0] for i in items if i.get_closest_marker("slow")
                    and shared_fixture_scope(i)}
    items.sort(key=lambda i: not (i.get_closest_marker("slow") or i.nodeid.split("::")[0] in slow_modules))
