"""Build the optional C extensions; neqdiag falls back to numpy for any that cannot be compiled."""

from setuptools import Extension, setup

setup(ext_modules=[
    Extension("neqdiag._ext._fastparse", ["neqdiag/_ext/fastparse.c"], extra_compile_args=["-O3"], optional=True),
    # -ffp-contract=off: no fused multiply-add, so the sums match numpy's bincount path bit for bit
    Extension("neqdiag._ext._fastbin", ["neqdiag/_ext/fastbin.c"],
              extra_compile_args=["-O3", "-ffp-contract=off"], optional=True),
    # the same for the cell-level kernels of the criteria and noise floors (numpy's operations, in order)
    Extension("neqdiag._ext._fastcrit", ["neqdiag/_ext/fastcrit.c"],
              extra_compile_args=["-O3", "-ffp-contract=off"], optional=True),
])
