"""The compiled parts, both optional (without a C compiler the install still succeeds and the
Python twins run): protocol/_stepcodec.c, the per-step codec (protocol/step_codec.py), and
plant_server/models/fe/_fekernel.c with _fesmall.c and _femulti.c, the FE catenary's per-step linear
algebra and its small contact/dropper system, of one pantograph and of several
(plant_server/models/fe/kernel.py, step.py, multi_step.py)."""
from setuptools import Extension, setup

setup(ext_modules=[
    Extension("protocol._stepcodec", ["protocol/_stepcodec.c"], optional=True, extra_compile_args=["-O2"]),
    Extension("plant_server.models.fe._fekernel",
              ["plant_server/models/fe/_fekernel.c", "plant_server/models/fe/_fesmall.c",
               "plant_server/models/fe/_femulti.c"],
              depends=["plant_server/models/fe/_febuf.h"], optional=True, extra_compile_args=["-O2"]),
])
