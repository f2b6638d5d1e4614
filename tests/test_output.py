"""Incremental atomic netCDF output: a killed run leaves no corrupt file; --resume continues."""

import os
import re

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


def test_killed_run_then_resume(tmp_path, killed_run):
    """A run killed after 3 frames leaves only OUT.nc.part (no OUT.nc); --resume completes it."""
    out = tmp_path / "r.nc"
    killed_run(out, lambda w_: analyze_frames(_frames(6, crash_after=3), writer=w_, **KW))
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


@pytest.mark.parametrize("killed", ["laying out the file", "writing the first frame"])
def test_a_run_killed_before_its_first_complete_frame_resumes_from_the_start(tmp_path, killed):
    """OUT.nc.part without a complete frame (killed while the writer laid the file out, its coordinates made
    and not its variables; or inside the first frame): --resume starts a new file, where it refused
    ('variable count is not in the file being resumed') although the interrupted run had said --resume
    would continue (a review found it with timeout -s INT)."""
    import netCDF4

    out = tmp_path / "k.nc"
    nc = netCDF4.Dataset(part_path(out), "w", format="NETCDF4")
    nc.createDimension("frame", None)
    for a, n in zip("xyz", (8, 8, 1)):
        nc.createDimension(a, n)
        nc.createVariable(a, "f8", (a,))[:] = np.arange(n)
    if killed == "writing the first frame":
        nc.createVariable("count", "f8", ("frame", "x", "y", "z"))[0] = np.ones((8, 8, 1))
        nc.createVariable("frame_complete", "i1", ("frame",))
    nc.close()
    w = NetCDFFrameWriter(out, resume=True)
    assert w.n_done == 0 and not os.path.exists(part_path(out))
    _, summary = analyze_frames(_frames(3), writer=w, **KW)
    w.close(success=True)
    _, ref = analyze_frames(_frames(3), **KW)
    assert summary["criteria"] == ref["criteria"]
    with xr.open_dataset(out) as disk:
        assert disk["timestep"].values.tolist() == [0, 10, 20]


def test_existing_output_needs_overwrite(tmp_path):
    (tmp_path / "x.nc").write_text("keep me")
    with pytest.raises(nd.NeqdiagError, match="exists; pass --overwrite"):
        NetCDFFrameWriter(tmp_path / "x.nc")
    assert (tmp_path / "x.nc").read_text() == "keep me"


class _IndexingWriter(NetCDFFrameWriter):
    """The writer as it was before the fast path: netCDF4's public indexing and xarray's transpose."""

    def write(self, ds, *, time, timestep):
        if self._nc is None:
            self._create(ds)
        nc, k = self._nc, self.n_done
        for name, da in ds.data_vars.items():
            nc.variables[name][k] = da.transpose(*(a for a in ("x", "y", "z") if a in da.dims)).values
        nc.variables["time"][k] = time
        nc.variables["timestep"][k] = timestep
        nc.variables["frame_complete"][k] = 1
        nc.sync()
        self.n_done += 1


def _odd_frames(n):
    """Frames with NaN, inf, negative zero, an int mask, a (z, y, x)-ordered and a 2-D (x, y) variable."""
    rng = np.random.default_rng(3)
    coords = {"x": np.arange(4.0), "y": np.arange(3.0), "z": np.arange(2.0)}
    for k in range(n):
        a = rng.normal(size=(4, 3, 2))
        a[0, 0, 0], a[1, 0, 0], a[2, 0, 0] = np.nan, np.inf, -0.0
        yield xr.Dataset({"a": (("x", "y", "z"), a, {"units": "m", "long_name": "field a"}),
                          "zyx": (("z", "y", "x"), rng.normal(size=(2, 3, 4)), {"units": "1"}),
                          "surface": (("x", "y"), rng.normal(size=(4, 3)), {"units": "m"}),
                          "flags": (("x", "y", "z"), rng.integers(0, 2**20, size=(4, 3, 2)).astype(np.int32),
                                    {"flag_masks": np.array([1, 2], np.int32), "flag_meanings": "p q"})},
                         coords=coords, attrs={"binning_method": "centre", "periodic": np.array([1, 0, 1], np.int8)})


@pytest.mark.parametrize("compress", [False, True])
def test_fast_write_gives_the_same_file_as_indexing(tmp_path, compress):
    """The direct put writes what netCDF4's indexing writes: values, dtypes, attributes, chunks, filters."""
    import h5py

    paths = []
    for cls, name in ((NetCDFFrameWriter, "fast.nc"), (_IndexingWriter, "ref.nc")):
        w = cls(tmp_path / name, compress=compress)
        for k, ds in enumerate(_odd_frames(3)):
            w.write(ds, time=0.5 * k if k != 1 else np.nan, timestep=-1 if k == 0 else 10 * k)
        w.set_attrs({"title": "t"})
        w.close(success=True)
        paths.append(tmp_path / name)
    with xr.open_dataset(paths[0]) as fast, xr.open_dataset(paths[1]) as ref:
        assert fast.identical(ref)
        assert fast["zyx"].dims == ("frame", "x", "y", "z")  # stored in the file's axis order
        np.testing.assert_array_equal(fast["zyx"].values[2], list(_odd_frames(3))[2]["zyx"].values.transpose(2, 1, 0))
    with h5py.File(paths[0]) as fast, h5py.File(paths[1]) as ref:
        for name in ref:
            f, r = fast[name], ref[name]
            assert (f.dtype, f.shape, f.chunks, f.compression, f.compression_opts, f.fillvalue) == \
                   (r.dtype, r.shape, r.chunks, r.compression, r.compression_opts, r.fillvalue), name
            assert f[()].tobytes() == r[()].tobytes(), name  # bit for bit, NaN payloads and -0.0 included
            assert dict(f.attrs).keys() == dict(r.attrs).keys(), name


class _CachingWriter(NetCDFFrameWriter):
    """The writer as it was before: every variable caches one chunk (the last frame's copy stays in memory)."""

    def _create(self, ds, replicates=None):
        super()._create(ds, replicates)
        for var in self._nc.variables.values():
            chunks = var.chunking()
            if isinstance(chunks, (list, tuple)):
                var.set_var_chunk_cache(size=int(np.prod(chunks)) * var.dtype.itemsize, nelems=1, preemption=1.0)


@pytest.mark.parametrize("compress", [False, True])
def test_fields_written_without_a_cached_chunk(tmp_path, compress):
    """Per-frame fields get a chunk cache below one chunk (HDF5 then keeps no copy of the frame), the
    1-D frame variables one chunk; the file holds what the one-chunk cache wrote, bit for bit,
    also after a resume (whose reopened variables get the same caches)."""
    import h5py

    frames = list(_odd_frames(4))
    paths = []
    for cls, name in ((NetCDFFrameWriter, "direct.nc"), (_CachingWriter, "cached.nc")):
        w = cls(tmp_path / name, compress=compress)
        for k, ds in enumerate(frames[:2]):
            w.write(ds, time=0.5 * k, timestep=10 * k)
        if cls is NetCDFFrameWriter:
            for var in w._nc.variables.values():
                if var.chunking() == "contiguous":  # the coordinates
                    continue
                chunk = int(np.prod(var.chunking())) * var.dtype.itemsize
                size = var.get_var_chunk_cache()[0]
                assert size < chunk if var.name in frames[0].data_vars else size >= chunk, var.name
            w.close(success=False)  # interrupted: resumed below
            w = cls(tmp_path / name, resume=True, compress=compress)
            assert w.n_done == 2
            for var in w._nc.variables.values():
                if var.name in frames[0].data_vars:
                    assert var.get_var_chunk_cache()[0] < int(np.prod(var.chunking())) * var.dtype.itemsize
        for k, ds in enumerate(frames[2:], start=2):
            w.write(ds, time=0.5 * k, timestep=10 * k)
        w.close(success=True)
        paths.append(tmp_path / name)
    with h5py.File(paths[0]) as a, h5py.File(paths[1]) as b:
        assert sorted(a) == sorted(b)
        for name in b:
            assert (a[name].dtype, a[name].shape, a[name].chunks, a[name].compression) == \
                   (b[name].dtype, b[name].shape, b[name].chunks, b[name].compression), name
            assert a[name][()].tobytes() == b[name][()].tobytes(), name


def test_resumed_run_with_bootstrap_gives_the_intervals_of_an_uninterrupted_one(tmp_path, killed_run):
    """Each frame's bootstrap replicates are written with it; --resume reads them back, so the confidence
    intervals (p_ci, PDF bands) of a killed and resumed run equal those of a run never killed."""
    kw = dict(KW, bootstrap=4, seed=7)
    out = tmp_path / "b.nc"
    killed_run(out, lambda w_: analyze_frames(_frames(5, crash_after=3), writer=w_, **kw))
    w2 = NetCDFFrameWriter(out, resume=True)
    assert (w2.n_done, w2.replicates_stored()) == (3, 4)
    _, resumed = analyze_frames(_frames(5), writer=w2, **kw)
    w2.close(success=True)
    _, whole = analyze_frames(_frames(5), **kw)
    assert "note" not in resumed["confidence"] and resumed["criteria"]["I_s"]["p_ci"] is not None
    assert resumed == whole
    with xr.open_dataset(out) as disk:  # the replicates in the file are the integers counted
        assert disk["bootstrap_hist_I_s"].shape == (5, 4, 80) and disk["bootstrap_hist_I_s"].dtype == np.int32


@pytest.mark.parametrize("other", [5, 0])
def test_resume_with_another_bootstrap_is_refused(tmp_path, other, killed_run):
    """Also without replicates (0): frames written without them would leave netCDF's fill value where a
    later resume reads counts."""
    out = tmp_path / "b.nc"
    killed_run(out, lambda w_: analyze_frames(_frames(4, crash_after=2), writer=w_, bootstrap=3, **KW))
    with pytest.raises(nd.NeqdiagError, match=r"carry 3 bootstrap replicates; resume with --bootstrap 3"):
        analyze_frames(_frames(4), writer=NetCDFFrameWriter(out, resume=True), bootstrap=other, **KW)


@pytest.mark.parametrize("change, named", [({"restitution": 0.5}, "restitution: 0.9 there, 0.5 now"),
                                            ({"criteria": "Kn_frac"}, "criteria: "),
                                            ({"cells": (4, 8, 1)}, "cells: [8, 8, 1] there, [4, 8, 1] now"),
                                            ({"method": "volume"}, "method: 'centre' there, 'volume' now")])
def test_resume_with_other_options_is_refused(tmp_path, killed_run, change, named):
    """The frames of the interrupted run and those of the resumed one are pooled as one run: resumed with
    another restitution, criteria selection, grid or mapping, they would mix (a changed criteria selection
    left netCDF's fill value 9.97e36 in I_s; another grid was a broadcast traceback). Refused, naming the
    option; the partial file is left as it was (a resume with the first options still completes it)."""
    out = tmp_path / "o.nc"
    killed_run(out, lambda w_: analyze_frames(_frames(6, crash_after=3), writer=w_, **KW))
    w = NetCDFFrameWriter(out, resume=True)
    with pytest.raises(nd.NeqdiagError, match=f"its frames were analysed with other options .*{re.escape(named)}"):
        analyze_frames(_frames(6), writer=w, **dict(KW, **change))
    w.close(success=False)
    w = NetCDFFrameWriter(out, resume=True)
    assert w.n_done == 3
    _, summary = analyze_frames(_frames(6), writer=w, **KW)
    w.close(success=True)
    assert summary["frames"] == 6


def test_a_resumed_run_counts_the_untimed_frames_it_read_back(tmp_path, killed_run):
    """frames_without_time counted only the frames analysed after the resume (2 of 5 here): the summary of a
    resumed run must be that of an uninterrupted one."""
    def untimed(n, crash_after=None):
        for s in _frames(n, crash_after):
            s.time = float("nan")  # as a LAMMPS dump without ITEM: TIME gives
            yield s

    out = tmp_path / "t.nc"
    killed_run(out, lambda w_: analyze_frames(untimed(5, crash_after=3), writer=w_, **KW))
    w2 = NetCDFFrameWriter(out, resume=True)
    _, resumed = analyze_frames(untimed(5), writer=w2, **KW)
    w2.close(success=True)
    _, whole = analyze_frames(untimed(5), **KW)
    assert resumed["frames_without_time"] == whole["frames_without_time"] == 5
    assert resumed == whole


def test_a_frame_killed_before_its_completion_flag_is_not_counted(tmp_path, killed_run):
    """A SIGINT inside a frame's writes (most often with --workers 2) left its fields but not its
    frame_complete flag: the unwritten flag (masked) counted as complete, timestep -1 followed, and every
    later --resume was refused ('timesteps 0, 10, 20, -1 are not the first frames selected now')."""
    import netCDF4

    out = tmp_path / "k.nc"
    killed_run(out, lambda w_: analyze_frames(_frames(6, crash_after=4), writer=w_, **KW))
    with netCDF4.Dataset(part_path(out), "a") as nc:  # frame 3 as a kill inside it leaves it
        nc.variables["frame_complete"][3] = np.ma.masked
        nc.variables["timestep"][3] = np.ma.masked
    w2 = NetCDFFrameWriter(out, resume=True)
    assert w2.n_done == 3 and w2.written_timesteps() == [0, 10, 20]
    _, summary = analyze_frames(_frames(6), writer=w2, **KW)
    w2.close(success=True)
    _, whole = analyze_frames(_frames(6), **KW)
    assert summary == whole
