"""Pipeline glue: the per-frame Dataset, read-ahead of the next frame."""

import numpy as np
import pytest
import xarray as xr

import neqdiag as nd
from neqdiag.criteria import compute_criteria
from neqdiag.noise import floor_fields, method_kappa
from neqdiag.pipeline import _frame_dataset
from neqdiag.synthetic import Hole

CRITERIA = ["I_s", "Kn_frac", "Kn_gran", "Kn_vel"]


def _parts():
    sc = Hole((6, 5, 1), 20)
    fields = nd.bin_particles(sc.sample(seed=1), sc.grid)
    crit = compute_criteria(fields, restitution=0.9, criteria=CRITERIA)
    floors, _ = floor_fields(fields, crit, CRITERIA, restitution=0.9, kappa=method_kappa(fields))
    return fields, crit, floors


def test_frame_dataset_is_the_merge():
    """Built directly, the frame's Dataset is the merge: same variables in the same order, attrs, coords."""
    fields, crit, floors = _parts()
    ref = xr.merge([fields, crit, xr.Dataset(floors, coords={a: fields[a] for a in "xyz"})],
                   combine_attrs="override")
    ds = _frame_dataset(fields, crit, floors)
    assert ds.identical(ref)
    assert list(ds.variables) == list(ref.variables) and list(ds.coords) == list(ref.coords)
    assert ds.attrs == fields.attrs


def test_frame_dataset_conflicts_still_go_through_the_merge():
    """A name in two parts with different values is the merge's conflict error, not a silent overwrite."""
    fields, crit, floors = _parts()
    crit["theta"] = fields["theta"] * 2.0
    with pytest.raises(xr.MergeError):
        _frame_dataset(fields, crit, floors)
