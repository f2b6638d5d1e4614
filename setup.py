"""Build the optional C parser; neqdiag falls back to numpy if it cannot be compiled."""

from setuptools import Extension, setup

setup(ext_modules=[Extension("neqdiag._ext._fastparse", ["neqdiag/_ext/fastparse.c"],
                             extra_compile_args=["-O3"], optional=True)])
