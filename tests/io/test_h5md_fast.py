"""The H5MD reader's fast path (hyperslabs of the present slots, no chunk cache) against its plain path.

``H5mdReader.fast = False`` reads every sample whole and selects the present slots with a
boolean mask, as the reader did before it was made fast. Both must give the same snapshots,
bit for bit and dtype for dtype, or the same error, on files laid out every way H5MD allows:
padded and gapped frames, float32 and big-endian data, unit attributes, time-independent and
separately sampled elements, repeated steps, triclinic boxes, other chunkings.
"""

import os
import warnings

import h5py
import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.io.h5md import H5mdReader, _chunk_rows, write_h5md
from neqdiag.snapshot import Snapshot

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
MDA = os.path.join(DATA, "h5md", "shear.mdanalysis.h5md")
F, N = 3, 50
FIELDS = ("positions", "velocities", "diameters", "box", "masses", "ids", "omegas", "periodic", "time",
          "timestep", "units", "source")


def _td(g, name, value, steps=None, unit=None, **kw):
    e = g.create_group(name)
    e.create_dataset("value", data=value, **kw)
    e["step"] = np.arange(len(value)) * 10 if steps is None else steps
    if unit:
        e["value"].attrs["unit"] = unit
    return e


def _file(path, *, ids=None, pos_dtype="f8", vel_dtype="f8", unit="m", edges=None, boundary=("periodic",) * 3,
          lower=True, chunks=None, gzip=True, userblock=0, edit=None):
    """An H5MD file of F frames x N slots, positions inside [0, 1] x [0, 2] x [0, 3].

    Datasets are contiguous (h5py's default for fixed-size data), or rechunked with ``chunks``.
    """
    rng = np.random.default_rng(7)
    with h5py.File(path, "w", userblock_size=userblock) as f:
        f.create_group("h5md").attrs["version"] = [1, 1]
        g = f.create_group("particles/all")
        box = g.create_group("box")
        box.attrs["boundary"] = np.array(boundary, dtype="S8")
        box.attrs["dimension"] = 3
        _td(box, "edges", np.tile([1.0, 2.0, 3.0], (F, 1)) if edges is None else edges)
        if lower:
            _td(box, "neqdiag_lower", np.zeros((F, 3)))
        pos = _td(g, "position", (rng.random((F, N, 3)) * [1, 2, 3]).astype(pos_dtype), unit=unit)
        pos["time"] = np.arange(F) * 0.5
        _td(g, "velocity", rng.normal(0, 1, (F, N, 3)).astype(vel_dtype), unit="m s-1")
        _td(g, "diameter", rng.uniform(0.01, 0.02, (F, N)))
        if ids is not None:
            _td(g, "id", ids)
        if edit:
            edit(g, rng)
    if chunks is not None:
        _rechunk(path, chunks, gzip)
    return str(path)


def _read(path, fast, **options):
    """(snapshots, warnings, error) of reading every frame with the fast path on or off."""
    frames, error = [], None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        old = H5mdReader.fast
        H5mdReader.fast = fast
        try:
            with H5mdReader(path, **options) as r:
                frames.extend(r)
        except (NeqdiagError, IndexError, ValueError) as exc:
            error = (type(exc), str(exc))
        finally:
            H5mdReader.fast = old
    return frames, [str(w.message) for w in caught], error


def _identical(a, b, what):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), what
        for k in a:
            _identical(a[k], b[k], f"{what}[{k!r}]")
    elif a is None or isinstance(a, (str, tuple, int, float)):
        assert type(a) is type(b) and (a == b or a != a and b != b), (what, a, b)
    else:
        assert a.dtype == b.dtype and a.shape == b.shape, (what, a.dtype, b.dtype, a.shape, b.shape)
        assert a.tobytes() == b.tobytes(), what


def _same_both_ways(path, **options):
    fast, plain = _read(path, True, **options), _read(path, False, **options)
    assert fast[1:] == plain[1:]  # warnings and error
    assert len(fast[0]) == len(plain[0])
    for a, b in zip(fast[0], plain[0]):
        for name in FIELDS:
            _identical(getattr(a, name), getattr(b, name), name)
        _identical(a.attrs, b.attrs, "attrs")
    return fast


IDS = np.tile(np.arange(1, N + 1), (F, 1))
PADDED = IDS.copy()
PADDED[1, 40:] = -1  # frame 1: 40 particles, H5MD-padded at the end
PADDED[2, 10:20] = -1  # frame 2: a gap in the middle


def _radius_mass_species(g, rng):
    del g["diameter"]
    _td(g, "radius", np.full((F, N), 4.0), unit="mm")
    g["mass"] = np.full(N, 2.5)  # time-independent
    g["mass"].attrs["unit"] = "g"
    _td(g, "species", rng.integers(1, 3, (F, N)).astype(np.int64))
    _td(g, "neqdiag_angular_velocity", rng.normal(0, 1, (F, N, 3)).astype("f4"))
    _td(g, "neqdiag_velocity_quantum", np.full((F, N, 3), 1e-9, "f4"))
    g.attrs["neqdiag_printed_precision"] = "vx=%g vy=%g vz=%g"


def _own_sampling(g, rng):
    for name in ("position", "velocity"):  # step 10 written twice (a rerun appended to the file)
        del g[f"{name}/step"]
        g[f"{name}/step"] = [0, 10, 10]
    _td(g, "species", rng.integers(1, 4, (2, N)).astype(np.int32), steps=[0, 10])
    _td(g, "mass", np.full(F, 3.0))  # one value per frame for every particle
    del g["box/edges"]
    _td(g["box"], "edges", [[1.0, 2.0, 3.0]], steps=[0])  # sampled once: holds for later steps
    del g["box/neqdiag_lower"]
    _td(g["box"], "neqdiag_lower", [[0.0, 0.0, 0.0], [0.0, 0.0, -0.1]], steps=[0, 5])
    _td(g["box"], "neqdiag_tilt", np.zeros((F, 3)))


def _velocity_other_n(g, rng):
    del g["velocity"]
    _td(g, "velocity", np.zeros((F, N + 1, 3)))


def _velocity_short(g, rng):
    del g["velocity"]
    _td(g, "velocity", np.zeros((1, N, 3)), steps=np.arange(F) * 10)  # steps for 3 samples, 1 stored


def _diameter_text(g, rng):
    del g["diameter"]
    _td(g, "diameter", np.full((F, N), b"x"))


def _nan_position(g, rng):
    g["position/value"][1, 7, 0] = np.nan


def _outside(g, rng):
    g["position/value"][...] -= 5.0  # no stored lower corner: the particles' minimum, with a warning


def _unwritten(g, fill=None, fill_time=None):
    """Velocity chunks of frame 1 never written: HDF5 gives the fill value (0, or ``fill``) there.

    ``fill_time='never'``: HDF5 defines no value there (the reader leaves such chunks to HDF5).
    """
    import h5py

    data = g["velocity/value"][()]
    del g["velocity/value"]
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_chunk((1, N, 3))
    if fill is not None:
        dcpl.set_fill_value(np.array(fill, data.dtype))
    if fill_time == "never":
        dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)
    dsid = h5py.h5d.create(g["velocity"].id, b"value", h5py.h5t.py_create(data.dtype),
                           h5py.h5s.create_simple(data.shape), dcpl=dcpl)
    v = h5py.Dataset(dsid)
    v[0], v[2] = data[0], data[2]


def _unwritten_ids(g, rng):
    """Ids in chunks of 16 slots with the last chunk of frame 0 never written (the file grew from 40
    slots to 50 after it, as our writer's files grow): HDF5 gives the fill value -1 there."""
    del g["id"]
    e = g.create_group("id")
    e["step"] = np.arange(F) * 10
    v = e.create_dataset("value", shape=(F, 40), maxshape=(None, None), chunks=(1, 16), dtype=np.int64,
                         fillvalue=-1)
    v[0] = np.arange(1, 41)
    v.resize(N, axis=1)
    v[1:] = IDS[1:]


def _external(g):
    """Velocity values in another file, reached by an external link."""
    other = g.file.filename + ".vel.h5"
    with h5py.File(other, "w") as f:
        f["v"] = g["velocity/value"][()]
    del g["velocity/value"]
    g["velocity/value"] = h5py.ExternalLink(other, "/v")


EMPTY_FRAME = IDS.copy()
EMPTY_FRAME[1] = -1  # frame 1 holds no particle


def _box_in_time(g, rng):
    """Box edges and lower corner changing from frame to frame (a compressed, sheared run)."""
    for name, value in (("edges", [[1.0, 2.0, 3.0], [1.5, 2.5, 3.5], [2.0, 3.0, 4.0]]),
                        ("neqdiag_lower", [[0.0, 0.0, 0.0], [-0.25, -0.25, -0.25], [-0.5, -0.5, -0.5]])):
        del g[f"box/{name}"]
        _td(g["box"], name, np.array(value))


def _fixed_diameter(g, rng):
    del g["diameter"]
    g["diameter"] = rng.uniform(0.01, 0.02, N)  # time-independent: one value per slot for every frame


def _no_slots(g, rng):
    """Position, velocity and diameter of 0 slots in every frame."""
    for name, tail in (("position", (3,)), ("velocity", (3,)), ("diameter", ())):
        del g[f"{name}/value"]
        g[name].create_dataset("value", shape=(F, 0, *tail), dtype="f8", chunks=(1, 1, *tail), maxshape=(None,) * (2 + len(tail)))


CASES = {
    "full": dict(ids=IDS),
    "a frame with no particle": dict(ids=EMPTY_FRAME),
    "no slots at all": dict(edit=_no_slots),
    "box changing in time": dict(ids=PADDED, edit=_box_in_time),
    "time-independent diameter": dict(ids=PADDED, edit=_fixed_diameter),
    "float32 in chunks of 7 slots": dict(ids=PADDED, pos_dtype="f4", vel_dtype="f4", chunks=(1, 7, 3), gzip=False),
    "float32, gzip": dict(ids=PADDED, pos_dtype="f4", vel_dtype="f4", chunks=(1, 16, 3)),
    "no ids": dict(),
    "padded and gapped": dict(ids=PADDED),
    "ids as floats": dict(ids=np.where(PADDED > 0, PADDED, -1).astype(float)),
    "every slot empty": dict(ids=np.full((F, N), -1)),
    "float32 in nm": dict(ids=PADDED, pos_dtype="f4", vel_dtype="f4", unit="nm"),
    "float16 velocities, no units": dict(vel_dtype="f2", unit=None),
    "big-endian": dict(ids=PADDED, pos_dtype=">f8", vel_dtype=">f4"),
    "radius, mass, species, omega, quanta": dict(ids=PADDED, edit=_radius_mass_species),
    "own sampling, repeated step": dict(edit=_own_sampling),
    "triclinic": dict(edges=np.tile([[1.0, 0, 0], [0.3, 2.0, 0], [0, 0, 3.0]], (F, 1, 1))),
    "non-periodic, no lower": dict(boundary=("periodic", "none", "none"), lower=False, edit=_outside),
    "chunks of 7 slots, gzip": dict(ids=PADDED, chunks=(1, 7, 3)),
    "chunks of 2 frames, gzip": dict(ids=PADDED, chunks=(2, 16, 3)),
    "chunks of 7 slots": dict(ids=PADDED, chunks=(1, 7, 3), gzip=False),
    "chunks of 2 frames": dict(ids=PADDED, chunks=(2, 16, 3), gzip=False),
    "chunk wider than a frame": dict(ids=PADDED, chunks=(1, 64, 3), gzip=False),
    "frame not written (refused: no fill value of the writer's)": dict(edit=lambda g, rng: _unwritten(g)),
    "frame not written, fill value 2.5": dict(edit=lambda g, rng: _unwritten(g, fill=2.5)),
    "ids: a chunk not written": dict(ids=IDS, edit=_unwritten_ids),
    "user block": dict(ids=PADDED, userblock=512),
    "behind an external link": dict(ids=PADDED, edit=lambda g, rng: _external(g)),
    "velocity of another N": dict(edit=_velocity_other_n),
    "velocity samples missing": dict(edit=_velocity_short),
    "diameter as text": dict(edit=_diameter_text),
    "NaN position": dict(ids=PADDED, edit=_nan_position),
}


@pytest.mark.parametrize("case", list(CASES))
def test_fast_path_gives_what_the_plain_path_gives(tmp_path, case):
    frames, _, error = _same_both_ways(_file(tmp_path / "p.h5", **CASES[case]))
    assert frames or error


def _rechunk(path, chunks, gzip=True):
    """Rewrite every per-particle dataset with ``chunks`` (gzip-compressed, as other tools may).

    (F, N) datasets take the first two chunk sizes.
    """
    with h5py.File(path, "r+") as f:
        g = f["particles/all"]
        for name in ("position", "velocity", "diameter", "id"):
            if name not in g:
                continue
            v = g[name]["value"]
            data, attrs = v[()], dict(v.attrs)
            del g[name]["value"]
            new = g[name].create_dataset("value", data=data, chunks=chunks[:data.ndim], maxshape=(None,) * data.ndim,
                                         compression="gzip" if gzip else None)
            new.attrs.update(attrs)


def test_cases_read_as_written(tmp_path):
    """The fast path is not only self-consistent: slots, units and errors come out as the files say."""
    got, _, _ = _read(_file(tmp_path / "a.h5", ids=PADDED), True)
    assert [s.n_particles for s in got] == [N, 40, N - 10]
    np.testing.assert_array_equal(got[2].ids, np.r_[1:11, 21:N + 1])
    with h5py.File(tmp_path / "a.h5") as f:
        np.testing.assert_array_equal(got[2].positions, f["particles/all/position/value"][2][PADDED[2] > 0])
    got, _, _ = _read(_file(tmp_path / "b.h5", ids=PADDED, pos_dtype="f4", unit="nm"), True)
    with h5py.File(tmp_path / "b.h5") as f:
        raw = f["particles/all/position/value"][1, :40]
    np.testing.assert_array_equal(got[1].positions, raw.astype(np.float64) * 1e-9)
    _, _, error = _read(_file(tmp_path / "c.h5", edit=_velocity_other_n), True)
    assert error[1].endswith(f"frame 0: particles/all/velocity has ({N + 1}, 3) values in this frame; "
                             f"position has {N} particles, so expected ({N}, 3)")
    got, _, _ = _read(_file(tmp_path / "d.h5", edit=_own_sampling), True)
    with h5py.File(tmp_path / "d.h5") as f:
        g = f["particles/all"]
        vel, species = g["velocity/value"][()], g["species/value"][()]
    for k, (s, sample) in enumerate(zip(got, [0, 1, 1])):
        np.testing.assert_array_equal(s.velocities, vel[k])  # the second step-10 frame takes the second
        np.testing.assert_array_equal(s.attrs["types"], species[sample].astype(np.int64))
        assert s.attrs["types"].dtype == np.int64
        np.testing.assert_array_equal(s.masses, np.full(N, 3.0))
    np.testing.assert_array_equal(got[2].box[:, 0], [0, 0, -0.1])  # lower corner of step 5 holds at 10
    # no lower corner stored and the particles a box length or so below 0: the box starts at their
    # minimum, with a warning on every axis (the periodic x too: its origin is a guess as well)
    got, caught, _ = _read(_file(tmp_path / "e.h5", boundary=("periodic", "none", "none"), lower=False,
                                 edit=_outside), True)
    with h5py.File(tmp_path / "e.h5") as f:
        raw = f["particles/all/position/value"][()]
    for k, s in enumerate(got):
        np.testing.assert_array_equal(s.box[:, 0], raw[k].min(axis=0))
        np.testing.assert_array_equal(s.box[:, 1], raw[k].min(axis=0) + [1, 2, 3])
    assert len(caught) == 3 * F and all("taking the box from their minimum" in w for w in caught)


@pytest.mark.parametrize("options", [{"diameter": 5e5}, {"diameter": 5e5, "need_velocity": False}])  # nm
def test_mdanalysis_file_same_both_ways(options):
    frames, _, error = _same_both_ways(MDA, **options)
    assert error is None and len(frames) == 7


def test_per_type_sizes_same_both_ways(tmp_path):
    path = _file(tmp_path / "p.h5", ids=PADDED, edit=_radius_mass_species)
    with h5py.File(path, "r+") as f:
        del f["particles/all/radius"]
    frames, _, error = _same_both_ways(path, type_diameter={1: 0.1, 2: 0.2}, type_density={1: 2.0, 2: 3.0})
    assert error is None and frames[0].masses is not None


def test_our_files_same_both_ways_and_as_the_text(tmp_path):
    """A LIGGGHTS insertion dump (0, 60, ... 300 particles) through write_h5md: padded frames."""
    src = os.path.join(DATA, "liggghts", "dump.insert.liggghts")
    write_h5md(tmp_path / "p.h5", iter_frames(src))
    frames, _, _ = _same_both_ways(str(tmp_path / "p.h5"))
    for a, b in zip(frames, iter_frames(src)):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.ids, b.ids)


def test_writer_chunks_hold_frames_without_bloat(tmp_path):
    """Chunks of (1, rows, ...): a frame in few whole chunks; a small file stays small."""
    assert [_chunk_rows(n) for n in (0, 100, 32768, 100_000, 10**6, 10**7)] == [4096, 4096, 4096, 12500,
                                                                                 65536, 65536]
    rng = np.random.default_rng(0)
    n, frames = 100, 40
    snaps = [Snapshot(positions=rng.random((n, 3)), velocities=rng.normal(size=(n, 3)), diameters=0.01,
                      box=[[0, 1]] * 3, timestep=k) for k in range(frames)]
    write_h5md(tmp_path / "s.h5", iter(snaps))
    with h5py.File(tmp_path / "s.h5") as f:
        assert f["particles/all/position/value"].chunks == (1, 4096, 3)
        assert f["particles/all/diameter/value"].chunks == (1, 4096)
    # per frame: position, velocity (3 float64) + diameter, id (1 x 8 bytes) in 4096-slot chunks
    # = 4096 * 64 B = 262 kB; 32768-slot chunks made this 8x larger
    assert os.path.getsize(tmp_path / "s.h5") < frames * 4096 * 64 * 1.1
    got = list(iter_frames(str(tmp_path / "s.h5")))
    for a, b in zip(got, snaps):
        np.testing.assert_array_equal(a.positions, b.positions)


def _copies(path, log=None, **options):
    """How many per-particle samples were copied from the file's bytes, and how many read by HDF5.

    ``log`` (a list) gets (dataset name, sample, copied) of each read.
    """
    from neqdiag.io import h5md

    counts = {True: 0, False: 0}
    orig = h5md._Element._read_raw

    def counted(self, raw, j, *a):
        copied = orig(self, raw, j, *a)
        counts[copied] += 1
        if log is not None:
            log.append((self.value.name, j, copied))
        return copied

    h5md._Element._read_raw = counted
    try:
        _read(path, True, **options)
    finally:
        h5md._Element._read_raw = orig
    return counts


def test_uncompressed_frames_are_copied_from_the_file(tmp_path):
    """Our writer's files, contiguous and uncompressed chunked data take the copy; the rest HDF5."""
    src = os.path.join(DATA, "lammps", "dump.shear.sorted.lammps")
    write_h5md(tmp_path / "w.h5", iter_frames(src))
    # 7 frames of id, position, velocity, diameter, mass, species and velocity quanta
    assert _copies(str(tmp_path / "w.h5")) == {True: 7 * 7, False: 0}
    # ids of 3 frames, position, velocity and diameter of frames 0 and 1 (frame 2 has a gap: read whole)
    assert _copies(_file(tmp_path / "c.h5", ids=PADDED)) == {True: 3 + 2 * 3, False: 0}
    assert _copies(_file(tmp_path / "k.h5", ids=PADDED, chunks=(2, 16, 3), gzip=False)) == {True: 9, False: 0}
    assert _copies(_file(tmp_path / "z.h5", ids=PADDED, chunks=(1, 7, 3))) == {True: 0, False: 9}  # gzip
    # a chunk never written is filled with the fill value the writer gave the dataset (2.5 here; NaN and -1 in
    # our writer's files), as HDF5 fills it; where the writer gave none (HDF5's default 0: particles at rest, a
    # killed writer's last frame) or fill time is never (whatever HDF5's buffer held), the frame is refused
    # before that element is read (which is why those cases are not in CASES)
    assert _copies(_file(tmp_path / "u.h5", edit=lambda g, rng: _unwritten(g, fill=2.5))) == {True: 9, False: 0}
    for name, kw in (("d.h5", {}), ("n.h5", {"fill_time": "never"})):
        log, never = [], _file(tmp_path / name, edit=lambda g, rng: _unwritten(g, **kw))
        _copies(never, log)
        velocity = [(j, copied) for name, j, copied in log if name == "/particles/all/velocity/value"]
        assert all(copied for _, _, copied in log) and velocity == [(0, True)]  # frame 1's velocity: never read
        frames, _, error = _read(never, True)
        assert len(frames) == 1 and issubclass(error[0], NeqdiagError) and "velocity/value: sample 1" in error[1]
        assert _read(never, False)[2] == error  # the same refusal without the fast path
    assert _copies(_file(tmp_path / "i.h5", ids=IDS, edit=_unwritten_ids)) == {True: 12, False: 0}
    assert _copies(_file(tmp_path / "x.h5", edit=lambda g, rng: _external(g))) == {True: 6, False: 3}
    assert _copies(_file(tmp_path / "b.h5", userblock=512)) == {True: 0, False: 0}  # no copy offered
    assert _copies(MDA, diameter=5e5) == {True: 14, False: 0}  # nm, as its positions


@pytest.mark.parametrize("case", ["chunks of 7 slots", "chunks of 2 frames", "frame not written, fill value 2.5",
                                  "ids: a chunk not written", "float32 in chunks of 7 slots"])
def test_chunks_looked_up_one_by_one_read_the_same(tmp_path, monkeypatch, case):
    """A dataset with more chunks than are listed at once (_LISTED_CHUNKS) finds each chunk in
    HDF5's index instead: the same snapshots, by the same path."""
    from neqdiag.io import h5md

    path = _file(tmp_path / "p.h5", **CASES[case])
    listed = _copies(path)
    monkeypatch.setattr(h5md, "_LISTED_CHUNKS", 0)
    _same_both_ways(path)
    assert _copies(path) == listed


def _address(a):
    return a.__array_interface__["data"][0]


def test_frame_block_reused_only_once_nothing_holds_it(tmp_path):
    """A frame is read into the previous frame's block only when no snapshot, array or view of it is
    left: a kept frame, or one array of it, keeps its values, and a streamed file reads as the plain path
    reads it."""
    src = os.path.join(DATA, "lammps", "dump.shear.sorted.lammps")
    path = str(tmp_path / "w.h5")
    write_h5md(path, iter_frames(src))  # 7 frames, every array in the frame's block
    plain = _read(path, False)[0]
    with H5mdReader(path) as r:
        it = iter(r)
        s0 = next(it)
        kept = s0.positions.copy()
        s1 = next(it)  # s0 alive: a fresh block
        assert not np.shares_memory(s0.positions, s1.positions)
        view, view_values = s1.velocities[::2, 1], s1.velocities[::2, 1].copy()
        del s0, s1
        s2 = next(it)  # s1's block (the reader's spare) is held by a view of one column: a fresh one
        assert not np.shares_memory(view, s2.velocities) and not np.shares_memory(view, s2.positions)
        assert np.array_equal(kept, plain[0].positions) and np.array_equal(view, view_values)
        del view, s2
        streamed, addresses = [], set()
        for k in range(3, len(plain)):
            s = next(it)
            addresses.add(_address(s.positions))
            streamed.append((k, {name: getattr(s, name).copy() for name in ("positions", "velocities", "diameters",
                                                                          "masses", "ids")}))
            del s  # dropped before the next is read: one block for all of them
        assert len(addresses) == 1
        # the block holds every array the frame's snapshot takes (a same address alone can be malloc's reuse: a
        # writer's table once took the place of the reader's, and the block held the types alone)
        assert {"id", "position", "velocity", "diameter", "mass"} <= set(r._regions[0])
    with H5mdReader(path) as r:  # one array kept across frames (a displacement from the previous frame)
        it, prev = iter(r), None
        for k in range(len(plain)):
            s = next(it)  # only ``prev`` holds the previous frame's block here
            if prev is not None:
                assert not np.shares_memory(prev, s.positions)
                np.testing.assert_array_equal(prev, plain[k - 1].positions)
            prev = s.positions
            del s
    for k, arrays in streamed:
        for name, value in arrays.items():
            _identical(value, getattr(plain[k], name), name)
