"""Incremental atomic netCDF output: a killed run leaves no corrupt file; --resume continues."""

import os

import numpy as np
import pytest
import xarray as xr

import neqdiag as nd
from neqdiag.output import NetCDFFrameWriter, part_path
from neqdiag.pipeline import analyze_frames
from neqdiag.synthetic import Hole

KW = dict(cells=(8, 8, 1), restitution=0.9)


def _frames(n, crash_after=None):
    sc = Hole((8, 8, 1), 30)
    for k in range(n):
        if crash_after is not None and k == crash_after:
            raise KeyboardInterrupt("killed")
        s = sc.sample(seed=k)
        s.timestep = 10 * k
        yield s


def test_streamed_file_equals_in_memory(tmp_path):
    mem, s1 = analyze_frames(_frames(4), **KW)
    w = NetCDFFrameWriter(tmp_path / "a.nc")
    none, s2 = analyze_frames(_frames(4), writer=w, **KW)
    w.close(success=True)
    assert none is None and s1["criteria"] == s2["criteria"]
    disk = xr.open_dataset(tmp_path / "a.nc")
    assert disk["timestep"].values.tolist() == [0, 10, 20, 30]
    for name in ("eps_s", "theta", "I_s", "Kn_vel", "flags"):
        np.testing.assert_array_equal(disk[name].values, mem[name].values)


def test_killed_run_then_resume(tmp_path):
    """A run killed after 3 frames leaves only OUT.nc.part (no OUT.nc); --resume completes it."""
    out = tmp_path / "r.nc"
    w = NetCDFFrameWriter(out)
    with pytest.raises(KeyboardInterrupt):
        try:
            analyze_frames(_frames(6, crash_after=3), writer=w, **KW)
        finally:
            w.close(success=False)
    assert not out.exists() and os.path.exists(part_path(out))
    w2 = NetCDFFrameWriter(out, resume=True)
    assert w2.n_done == 3
    _, summary = analyze_frames(_frames(6), writer=w2, **KW)
    w2.close(success=True)
    ref, ref_summary = analyze_frames(_frames(6), **KW)
    assert summary["frames"] == 6 and summary["criteria"] == ref_summary["criteria"]
    disk = xr.open_dataset(out)
    np.testing.assert_array_equal(disk["I_s"].values, ref["I_s"].values)
    assert not os.path.exists(part_path(out))


def test_existing_output_needs_overwrite(tmp_path):
    (tmp_path / "x.nc").write_text("keep me")
    with pytest.raises(nd.NeqdiagError, match="exists; pass --overwrite"):
        NetCDFFrameWriter(tmp_path / "x.nc")
    assert (tmp_path / "x.nc").read_text() == "keep me"
