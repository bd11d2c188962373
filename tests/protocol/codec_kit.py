"""Both implementations of the per-step codec (protocol/step_codec.py), for tests that hold
each of them to the same rules: the compiled one when this install built it, and the Python
twin always."""
import shutil

import pytest

from protocol import step_codec

compiled = step_codec.compiled_codec()  # None: no C compiler where this was installed

NEEDS_BUILD = shutil.which("cc") is not None or shutil.which("gcc") is not None
# Only where no C compiler was there to build it (test_step_codec.py fails a machine that had one
# and did not build it).
NEEDS_COMPILED = pytest.mark.skipif(compiled is None, reason="protocol._stepcodec was not built (no C compiler)")
PACKERS = [pytest.param(step_codec.py_pack_step, id="python"),
           pytest.param(getattr(compiled, "pack_step", None), id="compiled", marks=NEEDS_COMPILED)]
UNPACKERS = [pytest.param(step_codec.py_unpack_step, id="python"),
             pytest.param(getattr(compiled, "unpack_step", None), id="compiled", marks=NEEDS_COMPILED)]
