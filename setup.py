"""The one compiled part: protocol/_stepcodec.c, the per-step codec (protocol/step_codec.py).
Optional: without a C compiler the install still succeeds and the Python twin runs."""
from setuptools import Extension, setup

setup(ext_modules=[Extension("protocol._stepcodec", ["protocol/_stepcodec.c"], optional=True,
                             extra_compile_args=["-O2"])])
