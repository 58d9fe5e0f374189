"""Builds the C tick loop (dijit_gym/sim/_tick_loop.c); everything else is in pyproject.toml.

optional=True: without a C compiler the install still succeeds and the simulation runs its
numpy reference loop instead (slower, same results).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "dijit_gym.sim._tick_loop",
            sources=["dijit_gym/sim/_tick_loop.c"],
            extra_compile_args=["-O2", "-fno-fast-math", "-ffp-contract=off"],
            optional=True,
        )
    ]
)
