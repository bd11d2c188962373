"""Each package exports its public names from __init__.py, loaded on first use: importing a
package alone imports none of its modules but protocol.exports (plant-server run --help stays fast)."""
import importlib
import subprocess
import sys

import pytest
from protocol.exports import home
from tests.kit import ROOT

PACKAGES = ("protocol", "plant_server", "controller_client", "pantocosim")


@pytest.mark.parametrize("package", PACKAGES)
def test_every_exported_name_resolves_to_where_it_lives(package):
    pkg = importlib.import_module(package)
    assert pkg.__all__
    for name in pkg.__all__:
        obj = getattr(pkg, name)
        assert getattr(importlib.import_module(home(package, name)), name) is obj
    with pytest.raises(AttributeError):
        getattr(pkg, "no_such_name")


@pytest.mark.processes
def test_importing_the_packages_imports_none_of_their_modules():
    probe = ("import sys; import protocol, plant_server, controller_client, pantocosim; "
             "print(sorted(m for m in sys.modules if m.startswith(('protocol.', 'plant_server.', "
             "'controller_client.', 'pantocosim.', 'numpy')) and m != 'protocol.exports'))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
