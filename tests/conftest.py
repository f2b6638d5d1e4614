import os

import pytest

DATA = os.path.join(os.path.dirname(__file__), "..", "data")


@pytest.fixture
def data_dir():
    return os.path.abspath(DATA)
