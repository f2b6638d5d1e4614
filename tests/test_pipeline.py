"""Pipeline glue: the per-frame Dataset, read-ahead of the next frame."""

import warnings

import numpy as np
import pytest
import xarray as xr

import neqdiag as nd
from neqdiag.criteria import compute_criteria
from neqdiag.noise import floor_fields, method_kappa
from neqdiag.pipeline import _frame_dataset, analyze, analyze_frames
from neqdiag.synthetic import Hole

CRITERIA = ["I_s", "Kn_frac", "Kn_gran", "Kn_vel"]


def _parts():
    sc = Hole((6, 5, 1), 20)
    fields = nd.bin_particles(sc.sample(seed=1), sc.grid)
    crit = compute_criteria(fields, restitution=0.9, criteria=CRITERIA)
    floors, _ = floor_fields(fields, crit, CRITERIA, restitution=0.9, kappa=method_kappa(fields))
    theta_floor = xr.Variable(("x", "y", "z"), np.full(sc.grid.shape, 1e-9), {"units": "m2 s-2"})
    return fields, crit, floors, theta_floor


def test_frame_dataset_is_the_merge():
    """Built directly, the frame's Dataset is the merge: same variables in the same order, attrs, coords,
    indexes."""
    fields, crit, floors, theta_floor = _parts()
    ref = xr.merge([fields, crit.assign(theta_floor=theta_floor),
                    xr.Dataset(floors, coords={a: fields[a] for a in "xyz"})], combine_attrs="override")
    ds = _frame_dataset(fields, crit, floors, theta_floor)
    assert ds.identical(ref)
    assert list(ds.variables) == list(ref.variables) and list(ds.coords) == list(ref.coords)
    assert ds.attrs == fields.attrs and list(ds.xindexes) == list(ref.xindexes) == ["x", "y", "z"]
    assert all(ds.xindexes[a].equals(ref.xindexes[a]) for a in "xyz") and dict(ds.sizes) == dict(ref.sizes)
    ds["x"].attrs["changed"] = 1  # the frame's coordinates are its own: the parts keep theirs
    assert "changed" not in fields["x"].attrs and "changed" not in crit["x"].attrs


def test_frame_dataset_conflicts_still_go_through_the_merge():
    """A name in two parts with different values is the merge's conflict error, not a silent overwrite."""
    fields, crit, floors, theta_floor = _parts()
    crit["theta"] = fields["theta"] * 2.0
    with pytest.raises(xr.MergeError):
        _frame_dataset(fields, crit, floors, theta_floor)


KW = dict(cells=(6, 5, 1), restitution=0.9)


def _frames(n, fail_at=None, exc=None):
    sc = Hole((6, 5, 1), 20)
    for k in range(n):
        if k == fail_at:
            raise exc
        s = sc.sample(seed=k)
        s.timestep = k
        yield s


def test_read_ahead_gives_the_serial_results():
    on, s_on = analyze_frames(_frames(4), read_ahead=True, **KW)
    off, s_off = analyze_frames(_frames(4), read_ahead=False, **KW)
    assert on.identical(off) and s_on == s_off


@pytest.mark.parametrize("read_ahead", [True, False])
def test_reader_error_surfaces_after_the_frames_before_it(tmp_path, read_ahead):
    """A bad frame 2 stops the run with the reader's message once frames 0 and 1 are written."""
    from neqdiag.output import NetCDFFrameWriter

    w = NetCDFFrameWriter(tmp_path / "o.nc")
    bad = nd.NeqdiagError("dump.txt: frame 2, line 77: expected 9 columns, found 8")
    with pytest.raises(nd.NeqdiagError) as info:
        analyze_frames(_frames(5, fail_at=2, exc=bad), writer=w, read_ahead=read_ahead, **KW)
    assert info.value is bad and w.n_done == 2
    w.close(success=False)


def test_bad_line_in_a_real_dump_same_message(tmp_path):
    """A short atom line in frame 2 of a LAMMPS dump: the reader's message, after frames 0 and 1, with or
    without read-ahead."""
    from neqdiag.io.lammps import write_lammps_dump
    from neqdiag.output import NetCDFFrameWriter
    from neqdiag.pipeline import analyze

    path = tmp_path / "d.dump"
    write_lammps_dump(path, list(_frames(3)))
    lines = path.read_text().splitlines()
    starts = [k for k, line in enumerate(lines) if line.startswith("ITEM: ATOMS")]
    lines[starts[2] + 3] = " ".join(lines[starts[2] + 3].split()[:-1])
    path.write_text("\n".join(lines) + "\n")
    messages = []
    for read_ahead in (True, False):
        w = NetCDFFrameWriter(tmp_path / f"o{read_ahead}.nc")
        with pytest.raises(nd.NeqdiagError) as info:
            analyze(path, writer=w, read_ahead=read_ahead, **KW)
        assert w.n_done == 2, read_ahead
        w.close(success=False)
        messages.append(str(info.value))
    assert messages[0] == messages[1] and str(path) in messages[0], messages


class _Blocking:
    """Frame 0 at once, then a read that blocks until released; records when it is closed."""

    def __init__(self):
        import threading

        self.release, self.closed, self.reading = threading.Event(), threading.Event(), threading.Event()

    def __iter__(self):
        try:
            yield from _frames(1)
            self.reading.set()
            self.release.wait(30)
            yield from _frames(1)
        finally:
            self.closed.set()


def test_interrupt_does_not_wait_for_the_pending_read():
    """With read-ahead, Ctrl-C while the next frame is being read returns at once; the reader is closed
    once its read ends."""
    import time

    class Interrupt:
        def update(self):
            raise KeyboardInterrupt

    src = _Blocking()
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        analyze_frames(iter(src), progress=Interrupt(), read_ahead=True, **KW)
    assert time.perf_counter() - t0 < 20  # the pending read blocks for 30 s
    assert src.reading.wait(10) and not src.closed.is_set()
    src.release.set()
    assert src.closed.wait(10)


@pytest.mark.parametrize("closure,kw", [(None, None), ("carnahan_starling_1969", None), ("gidaspow_1994", {"eps_max": 0.6})])
def test_frame_floors_equal_those_of_the_public_steps(closure, kw):
    """analyze_frame's noise floors and below_noise_floor flags equal those of compute_criteria
    followed by floor_fields, bit for bit, for every closure."""
    from neqdiag.pipeline import analyze_frame

    sc = Hole((6, 5, 4), 12)
    snap = sc.sample(seed=2)
    ds = analyze_frame(snap, sc.grid, restitution=0.9, criteria=CRITERIA, closure=closure, closure_kwargs=kw)
    fields = nd.bin_particles(snap, sc.grid)
    crit = compute_criteria(fields, restitution=0.9, criteria=CRITERIA, closure=closure, closure_kwargs=kw)
    floors, low = floor_fields(fields, crit, CRITERIA, restitution=0.9, kappa=method_kappa(fields))
    for name, (_, values, _) in floors.items():
        np.testing.assert_array_equal(ds[name].values, values)
    below = np.logical_or.reduce(list(low.values()))
    assert np.array_equal(ds["flags"].values & nd.FLAGS["below_noise_floor"][0] > 0, below)
    assert any(m.any() and not m.all() for m in low.values())  # the floors split cells: a real comparison


@pytest.mark.parametrize("read_ahead", [False, True])
def test_previous_snapshot_freed_before_the_next_is_read(tmp_path, tracked_frames, read_ahead, monkeypatch):
    """One frame of particles in memory at a time (enumerate's reused tuple used to keep the last one
    alive while the next was read: two frames at once, the peak memory of a run), also when reading
    ahead: the reader thread reads the next frame once it has binned and dropped the last. (Binning is
    slowed down here, so that a read started earlier would find the snapshot being binned still alive.)"""
    import time

    from neqdiag import pipeline
    from neqdiag.output import NetCDFFrameWriter

    binning = pipeline.bin_with_cells
    monkeypatch.setattr(pipeline, "bin_with_cells", lambda *a, **k: (time.sleep(0.2), binning(*a, **k))[1])
    alive = []
    w = NetCDFFrameWriter(tmp_path / "o.nc")
    analyze_frames(tracked_frames(4, alive), cells=(4, 4, 1), restitution=0.9, writer=w, read_ahead=read_ahead)
    w.close(success=True)
    assert alive == [0, 0, 0, 0]


def test_read_ahead_reads_the_next_frame_while_this_one_is_written(tmp_path):
    """The overlap itself: writing frame 0 waits (at most 20 s) until frame 1 is being read; with
    read-ahead the reader thread gets there while the main thread is still in frame 0's write."""
    import threading

    from neqdiag.output import NetCDFFrameWriter

    reading = threading.Event()

    def frames():
        for k, s in enumerate(_frames(3)):
            if k == 1:
                reading.set()
            yield s

    class Waiting(NetCDFFrameWriter):
        waited = []

        def write(self, ds, **kw):
            if not self.n_done:
                self.waited.append(reading.wait(20))
            super().write(ds, **kw)

    w = Waiting(tmp_path / "o.nc")
    analyze_frames(frames(), writer=w, read_ahead=True, **KW)
    w.close(success=True)
    assert Waiting.waited == [True]


def test_read_ahead_bins_the_next_frame_while_this_ones_cells_are_analysed(tmp_path, monkeypatch):
    """With read-ahead the reader thread reads and bins frame 1 while the main thread analyses frame 0's
    cells (the analysis of frame 0's cells waits, at most 10 s, for frame 1 to be binned); without it
    frame 1 is binned only after frame 0 is written, and the wait runs out."""
    import threading

    from neqdiag import pipeline

    binned, waited = [], []
    second = threading.Event()
    binning, cells = pipeline.bin_with_cells, pipeline._cell_part

    def bin_with_cells(*a, **k):
        binned.append(threading.current_thread().name)
        if len(binned) == 2:
            second.set()
        return binning(*a, **k)

    def cell_part(*a, **k):
        if not waited:
            waited.append(second.wait(10))
        return cells(*a, **k)

    monkeypatch.setattr(pipeline, "bin_with_cells", bin_with_cells)
    monkeypatch.setattr(pipeline, "_cell_part", cell_part)
    on, _ = analyze_frames(_frames(3), read_ahead=True, **KW)
    assert waited == [True] and binned == ["neqdiag-read-ahead"] * 3
    off, _ = analyze_frames(_frames(3), read_ahead=False, **KW)
    assert on.identical(off)


@pytest.mark.parametrize("read_ahead", [True, False])
def test_an_interrupted_run_closes_its_input_at_once(read_ahead):
    """An interrupted run closes the input it read (its file) before the exception reaches the caller,
    also while the caller still holds that exception (a log, an interactive session's last traceback)."""
    import threading

    closed = threading.Event()

    def source():
        try:
            yield from _frames(5)
        finally:
            closed.set()

    class Interrupt:
        def update(self):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as held:
        analyze_frames(source(), progress=Interrupt(), read_ahead=read_ahead, **KW)
    assert held.value is not None and closed.wait(5)


def test_read_ahead_stops_after_an_error_and_at_the_end():
    """ReadAhead raises the iterable's error at the item that failed, then ends; a finished one stays
    finished."""
    from neqdiag.parallel import ReadAhead

    def items():
        yield 0
        raise ValueError("bad item 1")

    ra = ReadAhead(items())
    assert next(ra) == 0
    with pytest.raises(ValueError, match="bad item 1"):
        next(ra)
    with pytest.raises(StopIteration):
        next(ra)
    ra.close()
    ra = ReadAhead(iter([5]))
    assert list(ra) == [5] and list(ra) == []
    ra.close()


def test_read_ahead_only_when_asked(tmp_path, monkeypatch):
    """analyze() reads in one thread by default (reading ahead costs a frame of particles beside the
    cells: the memory target); read_ahead=True reads ahead, text and H5MD alike."""
    from neqdiag import parallel
    from neqdiag.io.h5md import write_h5md
    from neqdiag.io.lammps import write_lammps_dump

    snaps = list(_frames(2))
    write_lammps_dump(tmp_path / "a.dump", snaps)
    write_h5md(tmp_path / "a.h5", snaps)
    made = []
    real = parallel.ReadAhead
    monkeypatch.setattr(parallel, "ReadAhead", lambda *a, **k: made.append(1) or real(*a, **k))
    analyze(str(tmp_path / "a.dump"), **KW)
    analyze(str(tmp_path / "a.h5"), **KW)
    assert made == []
    analyze(str(tmp_path / "a.dump"), read_ahead=True, **KW)
    analyze(str(tmp_path / "a.h5"), read_ahead=True, **KW)
    assert made == [1, 1]


@pytest.mark.parametrize("read_ahead", [False, True])
def test_a_dump_frame_is_freed_before_its_cells_are_analysed(tmp_path, monkeypatch, read_ahead):
    """Once binned, a frame's particles are gone while its cells are analysed: the reader (a generator
    waiting for the next request) does not keep the snapshot it handed over (it used to, ~10 MB per 100k
    particles through all of the cell stages and the write)."""
    import gc
    import weakref

    from neqdiag import pipeline
    from neqdiag.io.lammps import write_lammps_dump

    path = tmp_path / "d.dump"
    write_lammps_dump(path, list(_frames(3)))
    refs, alive = [], []
    particles, cells = pipeline._particle_part, pipeline._cell_part

    def particle_part(snap, *a, **k):
        refs.append(weakref.ref(snap))
        return particles(snap, *a, **k)

    def cell_part(*a, **k):
        gc.collect()  # only references count
        # this is frame len(alive): its snapshot and those before it must be gone; the next one's may be
        # alive already, being read ahead in the thread (refs[-1] is then the next frame's)
        alive.append(any(r() is not None for r in refs[:len(alive) + 1]))
        return cells(*a, **k)

    monkeypatch.setattr(pipeline, "_particle_part", particle_part)
    monkeypatch.setattr(pipeline, "_cell_part", cell_part)
    analyze(str(path), read_ahead=read_ahead, **KW)
    assert alive == [False, False, False]


def test_counts_sent_with_a_frame_equal_counting_it_and_others_are_recounted():
    """A frame's statistics counted apart (``frame_numbers``, as a worker does) and added give what counting
    the frame gives; a count of other criteria, threshold or bins is not added but redone."""
    from neqdiag.criteria import expand_criteria
    from neqdiag.pipeline import _Accumulator, analyze_frame, frame_numbers

    sc = Hole((8, 8, 4), 30)
    wanted = expand_criteria(None)
    frames = [analyze_frame(sc.sample(seed=k), sc.grid, restitution=0.9, criteria=wanted) for k in range(3)]
    counted, sent = _Accumulator(wanted, 0.1, 10.0), _Accumulator(wanted, 0.1, 10.0)
    for k, ds in enumerate(frames):
        counted.add(ds.copy())
        other = ds.copy()
        other.attrs["_numbers"] = (frame_numbers(ds, wanted, 0.1, 10.0) if k != 1
                                   else frame_numbers(ds, wanted, 0.2, 10.0))  # another threshold: recounted
        sent.add(other)
    for c in wanted:
        assert sent.stats[c].counts == counted.stats[c].counts
        np.testing.assert_array_equal(sent.stats[c].hist, counted.stats[c].hist)
    assert (sent.flags, sent.below, sent.flagged_floor, sent.solids, sent.frames) == (
        counted.flags, counted.below, counted.flagged_floor, counted.solids, counted.frames)
    assert sent.stats["I_s"].n_solids > 0 and "_numbers" not in sent.first_attrs
    # the counts sent are the ones added: frame 0 sent with frame 2's counts adds frame 2's histogram
    hist = [frame_numbers(frames[k], wanted, 0.1, 10.0).stats["I_s"].hist for k in (0, 2)]
    assert not np.array_equal(*hist)  # two samples of the scene: their PDFs differ
    swapped = _Accumulator(wanted, 0.1, 10.0)
    ds = frames[0].copy()
    ds.attrs["_numbers"] = frame_numbers(frames[2], wanted, 0.1, 10.0)
    swapped.add(ds)
    np.testing.assert_array_equal(swapped.stats["I_s"].hist, hist[1])


def _periodic_frames(k=2):
    rng = np.random.default_rng(9)
    for t in range(k):
        pos = rng.random((600, 3)) * [0.03, 0.01, 0.01]
        yield nd.Snapshot(positions=pos, velocities=rng.normal(size=(600, 3)) * 0.1, diameters=1e-3,
                          box=((0, 0.03), (0, 0.01), (0, 0.01)), periodic=(True, False, False), timestep=t,
                          source="periodic.dump")


def test_bounds_on_a_periodic_axis_must_be_the_box():
    """--bounds narrower than a periodic box would fold every particle into them by the grid's length
    (eps_s doubled, the mean flow of the other half added): refused by axis. The box's own bounds, and
    wider bounds on a non-periodic axis, are fine."""
    with pytest.raises(nd.NeqdiagError, match=r"--bounds along x \[0, 0.015\] m differ from the periodic box "
                                              r"\[0, 0.03\] m"):
        analyze_frames(_periodic_frames(), cells=(3, 2, 2), restitution=0.9,
                       bounds=((0, 0.015), (0, 0.01), (0, 0.01)))
    ds, _ = analyze_frames(_periodic_frames(), cells=(3, 2, 2), restitution=0.9,
                           bounds=((0, 0.03), (-0.001, 0.011), (0, 0.01)))
    assert float(ds["count"].sum()) == 2 * 600


def test_input_units_are_those_the_frames_were_read_in(tmp_path):
    """A dump whose ITEM: UNITS says cgs is read in cgs whatever --units says: the outputs record cgs
    (not the option), and a --units other than the default that the file overrode is warned about."""
    from neqdiag.io.lammps import write_lammps_dump

    p = tmp_path / "cgs.dump"
    write_lammps_dump(p, list(_periodic_frames(1)), units="cgs")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds, summary = analyze(str(p), cells=(3, 2, 2), restitution=0.9)
    assert not [w for w in caught if "unit" in str(w.message)]  # no --units given: the file's style, silently
    assert summary["input_units"] == "cgs" and ds.attrs["input_units"] == "cgs"
    with pytest.warns(UserWarning, match="read in cgs units .* not the micro of --units"):
        _, summary = analyze(str(p), cells=(3, 2, 2), restitution=0.9, units="micro")
    assert summary["input_units"] == "cgs"
    # si given (not the default): warned too (helper-79's probe: si was never warned about, given or not)
    with pytest.warns(UserWarning, match="read in cgs units .* not the si of --units"):
        analyze(str(p), cells=(3, 2, 2), restitution=0.9, units="si")
    # a batch of files in two styles, no --units: each converted to SI, and said
    q = tmp_path / "si.dump"
    frames = list(_periodic_frames(2))
    for k, f in enumerate(frames):
        f.timestep = k + 10
    write_lammps_dump(q, frames[1:], units="si")
    with pytest.warns(UserWarning, match=r"read in more than one unit style \(cgs, si: their ITEM: UNITS\); each "
                                         "is converted to SI"):
        _, summary = analyze([str(p), str(q)], cells=(3, 2, 2), restitution=0.9)
    assert summary["input_units"] == "cgs, si"


def _wrapped_dump(path, flags="mm mm mm"):
    """Three frames of a spreading cloud in a LAMMPS dump whose box follows the particles (``boundary m``
    or ``s`` shrink-wraps it each frame): every frame's particles lie inside its own box only."""
    rng = np.random.default_rng(4)
    frames = []
    with open(path, "w") as fh:
        for k, spread in enumerate((1.0, 1.6, 2.5)):
            pos = 0.01 + (rng.random((300, 3)) - 0.5) * 0.01 * spread
            lo, hi = pos.min(axis=0) - 1e-4, pos.max(axis=0) + 1e-4
            fh.write(f"ITEM: TIMESTEP\n{100 * k}\nITEM: NUMBER OF ATOMS\n300\nITEM: BOX BOUNDS {flags}\n")
            fh.writelines(f"{lo[a]:.17g} {hi[a]:.17g}\n" for a in range(3))
            fh.write("ITEM: ATOMS id type x y z vx vy vz radius\n")
            vel = rng.normal(size=(300, 3))
            fh.writelines(f"{i + 1} 1 " + " ".join(f"{c:.17g}" for c in (*p, *v)) + " 0.0002\n"
                          for i, (p, v) in enumerate(zip(pos, vel)))
            frames.append((pos, lo, hi))
    return frames


@pytest.mark.parametrize("flags", ["mm mm mm", "ss ss fs"])
def test_shrink_wrapped_box_grid_covers_every_frame(tmp_path, flags):
    """A shrink-wrapped box grows with the particles: the grid spans the union of all frames' boxes
    (from the frame index) along those axes, so every frame is binned, each particle in the cell of
    its centre on that grid; serial and 2 workers alike."""
    p = tmp_path / "wrapped.dump"
    truth = _wrapped_dump(p, flags)
    lo = np.min([f[1] for f in truth], axis=0)
    hi = np.max([f[2] for f in truth], axis=0)
    ds, summary = analyze(str(p), cells=(4, 4, 4), restitution=0.9)
    np.testing.assert_allclose(summary["grid"]["bounds_m"], np.column_stack([lo, hi]), rtol=1e-15)
    grid = nd.Grid(tuple(zip(lo, hi)), (4, 4, 4))
    for k, (pos, _, _) in enumerate(truth):
        idx = nd.binning.cell_index(pos, grid)
        np.testing.assert_array_equal(ds["count"].values[k].ravel(), np.bincount(idx, minlength=64))
    ds2, _ = analyze(str(p), cells=(4, 4, 4), restitution=0.9, workers=2)
    np.testing.assert_array_equal(ds2["count"].values, ds["count"].values)


@pytest.mark.parametrize("tilt,union", [((0.002, 0, 0), True), ((0, 0, 0.002), False)])
def test_sheared_layer_with_a_free_surface_gets_the_union_grid(tmp_path, tilt, union):
    """``boundary p p fs`` with ``fix deform xy``: an xy tilt moves x, not z, so the grid still spans the union of
    the frames' z ranges (the free surface rises in frame 1; the first frame's grid refused it: a probe of
    LAMMPS runs). A yz tilt moves y, not z either; only a tilt of a wrapped axis's coordinate (xy, xz: x; yz: y)
    leaves the frames to their own checks."""
    p = tmp_path / "sheared.dump"
    rng = np.random.default_rng(3)
    tops = (0.006, 0.009)
    flags = "pp pp fs" if union else "pp ss pp"
    with open(p, "w") as fh:
        for k, top in enumerate(tops):
            pos = rng.random((200, 3)) * [0.01, 0.01, 0.0055]
            if not union:
                pos = pos[:, [0, 2, 1]]  # the wrapped axis is y
            pos[0, 2 if union else 1] = top - 1e-4
            xy, xz, yz = tilt
            bounds = [(0, 0.01 + max(0, xy, xz, xy + xz)), (0, 0.01), (0, 0.01)]
            bounds[2 if union else 1] = (0, top)
            bounds[1] = (bounds[1][0], bounds[1][1] + max(0, yz))
            fh.write(f"ITEM: TIMESTEP\n{100 * k}\nITEM: NUMBER OF ATOMS\n200\nITEM: BOX BOUNDS xy xz yz {flags}\n")
            fh.writelines(f"{lo:.17g} {hi:.17g} {t:.17g}\n" for (lo, hi), t in zip(bounds, tilt))
            fh.write("ITEM: ATOMS id type x y z vx vy vz radius\n")
            fh.writelines(f"{i + 1} 1 " + " ".join(f"{c:.17g}" for c in (*q, *rng.normal(size=3))) + " 0.0002\n"
                          for i, q in enumerate(pos))
    if not union:
        with pytest.raises(nd.NeqdiagError, match="outside the non-periodic y range"):
            analyze(str(p), cells=(2, 3, 2), restitution=0.9)
        return
    ds, summary = analyze(str(p), cells=(2, 2, 3), restitution=0.9)
    np.testing.assert_allclose(summary["grid"]["bounds_m"][2], [0, 0.009], rtol=1e-15)
    assert summary["frames"] == 2 and ds["count"].values.sum(axis=(1, 2, 3)).tolist() == [200, 200]


def test_fixed_box_that_particles_leave_is_still_refused(tmp_path):
    """Boundaries f (a fixed box): a later frame's particles outside the first frame's box are an
    error as before (the union is for shrink-wrapped axes only)."""
    p = tmp_path / "fixed.dump"
    _wrapped_dump(p, "ff ff ff")
    with pytest.raises(nd.NeqdiagError, match="outside"):
        analyze(str(p), cells=(4, 4, 4), restitution=0.9)


def test_resumed_run_with_every_frame_written_records_the_files_units(tmp_path, resumed_run):
    """Killed after its last frame was written, then resumed: no frame is analysed again, and the
    units recorded are still the file's (cgs), read from its header, not --units' default."""
    from neqdiag.io.lammps import write_lammps_dump

    p = tmp_path / "cgs.dump"
    write_lammps_dump(p, list(_periodic_frames(2)), units="cgs")
    out = tmp_path / "o.nc"
    summary = resumed_run(out, lambda w, prog: analyze(str(p), cells=(3, 2, 2), restitution=0.9, writer=w,
                                                       progress=prog), 2)
    assert summary["input_units"] == "cgs"
    with xr.open_dataset(out) as ds:
        assert ds.attrs["input_units"] == "cgs"


def test_a_periodic_box_that_changes_within_a_file_is_refused_with_a_way_out(tmp_path):
    """fix deform compresses a periodic box: one grid cannot follow it. The error names the frame's box
    and the grid's, and says how to go on with one file (--frames START:STOP per box)."""
    from neqdiag.io.lammps import write_lammps_dump

    rng = np.random.default_rng(2)
    snaps = [nd.Snapshot(rng.random((200, 3)) * [lx, 0.01, 0.01], rng.normal(0, 0.1, (200, 3)), 4e-4,
                         [[0, lx], [0, 0.01], [0, 0.01]], (True, True, True), timestep=100 * k)
             for k, lx in enumerate((0.01, 0.0096))]
    dump = tmp_path / "deform.dump"
    write_lammps_dump(dump, snaps)
    with pytest.raises(nd.NeqdiagError, match=r"frame 1: the periodic box along x is \[0, 0.0096\] m but the "
                                              r"grid \(from .*deform.dump, frame 0\) spans \[0, 0.01\] m: "
                                              ".*--frames START:STOP"):
        analyze(str(dump), cells=(3, 3, 3), restitution=0.9)
    ds, _ = analyze(str(dump), cells=(3, 3, 3), restitution=0.9, frames="1:2")  # the way out
    assert ds.sizes["frame"] == 1
    # two files: the grid's file is named (the inputs go in timestep order, not as given: 'from frame 0'
    # blamed the other file)
    write_lammps_dump(tmp_path / "a.dump", snaps[1:])
    write_lammps_dump(tmp_path / "b.dump", [snaps[0]])
    with pytest.raises(nd.NeqdiagError, match=r"a.dump, frame 0: the periodic box .* grid \(from .*b.dump, frame 0\)"):
        analyze([str(tmp_path / "a.dump"), str(tmp_path / "b.dump")], cells=(3, 3, 3), restitution=0.9)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_grid_that_cannot_fit_in_memory_is_refused_before_it_is_allocated(monkeypatch, workers):
    """Below the 1e9-cell limit a grid can still exceed the machine: 400^3 cells (~26 GB) grew until the
    system killed the process on a 24 GB machine. The machine's memory is set to 1 GiB here: 150^3 cells
    at 0.4 kB need 1.26 GiB, refused with the numbers before anything is allocated; 100^3 (0.37 GiB)
    passes the check; with 2 processes (the parent and a worker, each with its grid) 120^3 (0.64 GiB each,
    1.29 GiB) is refused, naming --workers."""
    import neqdiag.binning
    from neqdiag.grid import Grid
    from neqdiag.pipeline import check_grid_memory

    monkeypatch.setattr(neqdiag.binning, "_memory_bytes", lambda: 2**30)
    box = ((0, 1), (0, 1), (0, 1))
    with pytest.raises(nd.NeqdiagError, match=r"cells 150 x 150 x 150 \(3.38e\+06\): the analysis holds about 0.4 kB "
                                              r"a cell, 1.3 GiB, more than this machine's 1.0 GiB of memory; use "
                                              "fewer cells$"):
        check_grid_memory(Grid(box, (150, 150, 150)))
    check_grid_memory(Grid(box, (100, 100, 100)), processes=workers)
    if workers == 2:
        with pytest.raises(nd.NeqdiagError, match=r"in each of 2 processes, 1.3 GiB, .* fewer cells or fewer --workers"):
            check_grid_memory(Grid(box, (120, 120, 120)), processes=2)
    sc = Hole((4, 4, 4), 20.0, eps_s=0.3, depth=0.8)
    with pytest.raises(nd.NeqdiagError, match=r"cells 150 x 150 x 150"):
        analyze_frames([sc.sample(seed=0)], cells=(150, 150, 150), restitution=0.9)


def test_a_file_named_twice_is_read_once(tmp_path, monkeypatch):
    """``a.dump ./a.dump`` or a glob and a name of the same file: its frames would count twice in p."""
    from neqdiag.pipeline import expand_inputs

    for name in ("a.dump", "b.dump"):
        (tmp_path / name).write_text("x")
    monkeypatch.chdir(tmp_path)
    with pytest.warns(UserWarning, match=r"\./a.dump: given twice \(also as a.dump\): read once"):
        assert expand_inputs(["a.dump", "./a.dump"]) == ["a.dump"]
    with pytest.warns(UserWarning, match=r"a.dump: given twice"):
        assert expand_inputs(["*.dump", "a.dump"]) == ["a.dump", "b.dump"]


def test_an_existing_name_with_glob_characters_is_that_file(tmp_path, monkeypatch):
    """``run[1].dump`` (as a shell's expansion of ``odd/*`` passes it) was taken as a pattern, which matched
    nothing: 'no file matches', and the whole batch failed; a name with '*' would have pulled in others."""
    from neqdiag.pipeline import expand_inputs

    for name in ("run[1].dump", "run1.dump", "a*.dump", "ab.dump"):
        (tmp_path / name).write_text("x")
    monkeypatch.chdir(tmp_path)
    assert expand_inputs(["run[1].dump"]) == ["run[1].dump"]
    assert expand_inputs(["a*.dump"]) == ["a*.dump"]
    assert expand_inputs(["run[0-9].dump"]) == ["run1.dump"]  # no such file: a pattern


def test_frames_without_a_time_are_counted_and_said(tmp_path):
    """A LAMMPS dump without ITEM: TIME (LAMMPS' default, every LIGGGHTS dump) gives NaN times: said once
    and counted in the summary (they were NaN in the output silently); --dt gives step x dt and no note."""
    import os
    import warnings

    path = os.path.join(os.path.dirname(__file__), "data", "lammps", "dump.shear.lammps")
    with pytest.warns(UserWarning, match=r"(\d+) frame\(s\) have no time .*--dt DT gives time = step x DT") as rec:
        ds, summary = analyze(path, **KW)
    said = [str(w.message) for w in rec if "have no time" in str(w.message)]
    assert len(said) == 1 and said[0].startswith(f"{ds.sizes['frame']} frame(s)")
    assert summary["frames_without_time"] == ds.sizes["frame"] and np.isnan(ds["time"].values).all()
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*have no time")
        ds, summary = analyze(path, reader_options={"dt": 1e-6}, **KW)
    assert summary["frames_without_time"] == 0
    np.testing.assert_allclose(ds["time"].values, ds["timestep"].values * 1e-6, rtol=1e-15)


def test_a_reading_option_for_some_inputs_of_a_batch_goes_to_those(tmp_path):
    """--dt for the LAMMPS dump beside an H5MD file was refused ('do not apply to h5md files'), so such a
    batch could have no times and no --time-range, though the warning and the error said to pass --dt. An
    option that applies to none of the inputs is still refused. Serial and --workers 2 agree."""
    import os

    from neqdiag.io import iter_frames
    from neqdiag.io.h5md import write_h5md

    bed = os.path.join(os.path.dirname(__file__), "..", "data", "bed", "dump.bed.liggghts")
    later = [s for s in iter_frames(bed, dt=2.5e-6)][5:]  # 1.8, 1.9, 2.0 s, with their times
    write_h5md(tmp_path / "later.h5", later)
    kw = dict(cells=(20, 1, 27), restitution=0.9, reader_options={"dt": 2.5e-6}, time_range="1.35:1.95",
              criteria="I_s")
    with pytest.warns(UserWarning, match="occur more than once"):  # the same steps in both inputs
        serial, _ = analyze([bed, str(tmp_path / "later.h5")], **kw)
        parallel, _ = analyze([bed, str(tmp_path / "later.h5")], workers=2, **kw)
    assert serial["time"].values.tolist() == pytest.approx([1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 1.8, 1.9], rel=1e-12)
    xr.testing.assert_identical(serial, parallel)
    import shutil

    shutil.copy(bed, tmp_path / "copy.liggghts")
    with pytest.raises(nd.NeqdiagError, match=r"option\(s\) group apply to none of the inputs \(lammps files\)"):
        analyze([bed, str(tmp_path / "copy.liggghts")], cells=(20, 1, 27), restitution=0.9,
                reader_options={"group": "all"})


def test_a_batch_whose_first_input_refuses_an_option_runs_with_workers(tmp_path):
    """With --workers the parent read the first input (in time order) alone and strictly: an H5MD file
    ahead of the dump refused --dt although the serial run took it; per-rank pieces in such a batch
    opened their files strictly too."""
    import glob
    import os

    from neqdiag.io import iter_frames
    from neqdiag.io.h5md import write_h5md

    data = os.path.join(os.path.dirname(__file__), "data")
    bed = os.path.join(data, "..", "..", "data", "bed", "dump.bed.liggghts")
    early = [s for s in iter_frames(bed, dt=2.5e-6)][:2]
    for s in early:
        s.timestep -= 520000  # before the dump's first step: the H5MD file comes first
        s.time -= 1.3
    write_h5md(tmp_path / "early.h5", early)
    kw = dict(cells=(20, 1, 27), restitution=0.9, reader_options={"dt": 2.5e-6}, criteria="I_s")
    serial, _ = analyze([str(tmp_path / "early.h5"), bed], **kw)
    parallel, _ = analyze([str(tmp_path / "early.h5"), bed], workers=2, **kw)
    xr.testing.assert_identical(serial, parallel)
    assert serial.sizes["frame"] == 10
    pieces = sorted(glob.glob(os.path.join(data, "lammps", "pieces", "dump.proc.*.lammps")))
    table = tmp_path / "t.csv"
    table.write_text("x,y,z,vx,vy,vz,diameter\n0.001,0.002,0.001,0.1,0.2,0.3,0.0005\n")
    for workers in (1, 2):
        with pytest.warns(UserWarning):
            ds, _ = analyze([*pieces, str(table)], cells=(3, 3, 1), restitution=0.9, criteria="I_s", workers=workers,
                            reader_options={"box": [[0, 0.012], [0, 0.01], [0, 0.005]]}, frames="0:2")
        assert ds.sizes["frame"] == 2


def test_an_option_for_none_of_a_batch_of_pieces_and_a_table_is_refused(tmp_path):
    import glob
    import os

    pieces = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "data", "lammps", "pieces",
                                           "dump.proc.*.lammps")))
    table = tmp_path / "t.csv"
    table.write_text("x,y,z,vx,vy,vz,diameter\n0.001,0.002,0.001,0.1,0.2,0.3,0.0005\n")
    with pytest.raises(nd.NeqdiagError, match=r"option\(s\) group apply to none of the inputs \(lammps, table"):
        analyze([*pieces, str(table)], cells=(3, 3, 1), restitution=0.9, reader_options={"group": "all"})
