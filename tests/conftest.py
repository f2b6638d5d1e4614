import os

import pytest

DATA = os.path.join(os.path.dirname(__file__), "..", "data")


@pytest.fixture
def data_dir():
    return os.path.abspath(DATA)


# tests/data holds the scripts that made the data (LAMMPS runs, vtk and MDAnalysis writers):
# not tests, and not to be imported by --doctest-modules
collect_ignore_glob = ["data/*"]
