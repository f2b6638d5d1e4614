"""The notebooks in notebooks/ run top to bottom (nbclient, ipykernel) on bundled data and LAMMPS."""

import os

import nbformat
import pytest
from nbclient import NotebookClient

NB_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "notebooks")
NOTEBOOKS = ["quickstart.ipynb", "criteria_walkthrough.ipynb", "validation_scenes.ipynb", "structures.ipynb"]


def test_notebooks_are_listed():
    """Every notebook in notebooks/ is executed here."""
    assert sorted(f for f in os.listdir(NB_DIR) if f.endswith(".ipynb")) == sorted(NOTEBOOKS)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs(name):
    """The notebook executes without an error in any cell, within 5 minutes per cell."""
    nb = nbformat.read(os.path.join(NB_DIR, name), as_version=4)
    client = NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": NB_DIR}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    images = [o for c in nb.cells for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert len(images) >= 3  # the figures were drawn
