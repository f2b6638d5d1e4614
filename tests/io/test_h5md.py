"""H5MD: our writer round-trips every input; a file from MDAnalysis's writer reads correctly."""

import os
import warnings

import h5py
import numpy as np
import pytest
import xarray as xr

from neqdiag import Grid, bin_particles
from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.io.h5md import unit_factor, write_h5md

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
SORTED = os.path.join(DATA, "lammps", "dump.shear.sorted.lammps")
SHEAR = os.path.join(DATA, "lammps", "dump.shear.lammps")
GZ = os.path.join(DATA, "lammps", "dump.shear.lammps.gz")
INSERT = os.path.join(DATA, "liggghts", "dump.insert.liggghts")
MDA = os.path.join(DATA, "h5md", "shear.mdanalysis.h5md")  # written by MDAnalysis 2.11 (make_mdanalysis_h5md.py)


def _same(a, b):
    for name in ("positions", "velocities", "diameters", "box", "masses", "ids", "omegas"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.periodic == b.periodic and a.timestep == b.timestep
    assert a.time == b.time or (np.isnan(a.time) and np.isnan(b.time))


@pytest.mark.parametrize("src", [SORTED, INSERT])
def test_round_trip_loses_nothing(tmp_path, src):
    out = tmp_path / "p.h5"
    ref = list(iter_frames(src))
    assert write_h5md(out, iter(ref)) == len(ref)
    got = list(iter_frames(str(out)))
    assert len(got) == len(ref)
    for a, b in zip(got, ref):
        _same(a, b)
        if b.n_particles:
            np.testing.assert_array_equal(a.attrs["velocity_quantum"], b.attrs["velocity_quantum"])
        if "tilt" in b.attrs:
            np.testing.assert_array_equal(a.attrs["tilt"], b.attrs["tilt"])
        if "types" in b.attrs:
            np.testing.assert_array_equal(a.attrs["types"], b.attrs["types"])


def test_layout_follows_h5md(tmp_path):
    out = tmp_path / "p.h5"
    write_h5md(out, iter_frames(SORTED), author="me")
    with h5py.File(out) as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        assert f["h5md/author"].attrs["name"] == "me" and f["h5md/creator"].attrs["name"] == "neqdiag"
        g = f["particles/all"]
        assert [b.decode() for b in g["box"].attrs["boundary"]] == ["periodic"] * 3
        assert g["box"].attrs["dimension"] == 3
        assert g["position/value"].shape == (7, 300, 3) and g["position/value"].attrs["unit"] == "m"
        assert g["velocity/value"].attrs["unit"] == "m s-1" and g["position/time"].attrs["unit"] == "s"
        assert list(g["position/step"][()]) == list(range(4000, 16001, 2000))
        assert g["diameter/value"].shape == (7, 300)


def test_fields_identical_from_text_gz_and_h5md(tmp_path):
    """Binning the same particles read from text, compressed text and H5MD gives identical fields.

    dump.shear.lammps and dump.shear.lammps.gz were written by LAMMPS in the same run and atom
    order (the gzip one by dump custom/gz); the H5MD file is converted from the text dump.
    """
    out = tmp_path / "p.h5"
    write_h5md(out, iter_frames(SHEAR))
    sources = [iter_frames(SHEAR), iter_frames(GZ), iter_frames(str(out))]
    for a, b, c in zip(*sources):
        grid = Grid.from_box(a.box, (2, 5, 2), a.periodic)
        fa, fb, fc = (bin_particles(s, grid) for s in (a, b, c))
        xr.testing.assert_identical(fa, fb)
        xr.testing.assert_identical(fa, fc)


def test_mdanalysis_file_reads_in_si():
    """MDAnalysis wrote nm, nm/ps and ps from the same particles: agree with the text dump to float32."""
    got = list(iter_frames(MDA, diameter=5e5))  # nm, the unit of its positions: 0.5 mm
    ref = list(iter_frames(SORTED))
    assert len(got) == 7
    for g, r in zip(got, ref):
        o = np.argsort(r.ids)
        np.testing.assert_array_equal(g.box, [[0, 0.01], [0, 0.01], [0, 0.005]])
        assert g.periodic == (True, True, True)
        # float32 in nm: spacing at 1e7 nm is 1 nm -> 0.5e-9 m rounding, plus the wrapped x
        np.testing.assert_allclose(g.positions, r.positions[o], rtol=0, atol=1.01e-9)
        # float32 relative spacing 2^-23 = 1.2e-7 of |v| <= 0.6 m/s
        np.testing.assert_allclose(g.velocities, r.velocities[o], rtol=0, atol=1.2e-7 * 0.6)
        assert "velocity_quantum" in g.attrs  # float32 velocities carry a precision floor
    assert [g.time for g in got] == pytest.approx([0.002 * k for k in range(7)])  # 2e9 ps steps


def test_a_diameter_given_for_an_h5md_file_is_in_the_unit_of_its_positions():
    """MDAnalysis writes nm: --diameter 5e5 is 0.5 mm, as a text dump's --diameter is in its length unit
    (it was taken in metres, the --units style, whatever the file's unit attribute)."""
    (s,) = list(iter_frames(MDA, diameter=5e5, frames="0"))
    np.testing.assert_allclose(s.diameters, 5e-4, rtol=1e-15)


def test_mdanalysis_file_needs_a_diameter():
    with pytest.raises(NeqdiagError, match=r"frame 0: no 'radius' or 'diameter' column and no diameter given .*"
                                           r"particles/trajectory has: box position velocity"):
        list(iter_frames(MDA))


def test_not_h5md(tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["a"] = 1
    with pytest.raises(NeqdiagError, match=r"x.h5: not an H5MD file: no 'h5md' and 'particles' groups"):
        list(iter_frames(str(p)))


@pytest.mark.parametrize("unit,si", [("nm", 1e-9), ("nm ps-1", 1e3), ("Angstrom", 1e-10), ("mm/ms", 1.0),
                                     ("kg", 1.0), ("g", 1e-3), ("cm s-2", 1e-2), ("fs", 1e-15), ("um", 1e-6),
                                     # UDUNITS forms: a numeric factor, '.' as product, '^' before exponents
                                     ("1e-3 m", 1e-3), ("0.001 m", 1e-3), (".5 m", 0.5), ("10 nm", 1e-8),
                                     ("nm.ps-1", 1e3), ("m s^-1", 1.0), ("s^-1", 1.0), ("kg m-3", 1.0),
                                     ("1", 1.0), ("µm", 1e-6),
                                     # H5MD units module: a number with a power ('10+3 m' is a kilometre),
                                     # '**' powers, all SI prefixes, the middle dot, hours
                                     ("10+3 m", 1e3), ("10-3 m s-1", 1e-3), ("m s**-1", 1.0), ("Ang", 1e-10),
                                     ("dm", 0.1), ("dam", 10.0), ("Mm", 1e6), ("as", 1e-18), ("m·s-1", 1.0),
                                     ("km/h", 1 / 3.6), ("meter", 1.0), ("10**-3 m", 1e-3)])
def test_unit_strings(unit, si):
    assert unit_factor(unit) == pytest.approx(si, rel=1e-15)


def test_unknown_unit():
    with pytest.raises(NeqdiagError, match="unknown unit 'furlong' in 'furlong'"):
        unit_factor("furlong")
    # '-1' apart from its symbol is no power: it was read as a factor -1, flipping the velocities' sign
    for bad in ("m/s/s", "3x", "m#", "m s -1", "-1 m", "0 m", "m0"):
        with pytest.raises(NeqdiagError, match="cannot read the unit"):
            unit_factor(bad)


@pytest.mark.parametrize("dim, unit, ok", [("length", "nm", True), ("length", "ps", False),
                                           ("velocity", "nm ps-1", True), ("velocity", "nm", False),
                                           ("mass", "kg", True), ("mass", "m", False), ("time", "fs", True),
                                           ("time", "m", False), ("velocity", "km/h", True)])
def test_a_unit_of_another_dimension_is_refused(dim, unit, ok):
    if ok:
        assert unit_factor(unit, dim) > 0
    else:
        with pytest.raises(NeqdiagError, match=f"the unit {unit!r} is not a unit of {dim}"):
            unit_factor(unit, dim)


def test_a_unit_attribute_of_another_dimension_names_its_dataset(tmp_path):
    """A position in 'ps' (a writer's mistake) was applied as a factor of 1e-12, without a word."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        f["particles/all/velocity/value"].attrs["unit"] = "nm"
    with pytest.raises(NeqdiagError, match=r"/particles/all/velocity/value: its unit 'nm' is not a unit of velocity "
                                           r"\(length\)"):
        list(iter_frames(str(out)))


def test_a_unit_attribute_that_cannot_be_read_names_its_dataset(tmp_path):
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        g = next(iter(f["particles"].values()))
        g["velocity/value"].attrs["unit"] = "furlong fortnight-1"
    with pytest.raises(NeqdiagError, match=r"two.h5: /particles/\w+/velocity/value: its unit attribute: "
                                           r"unknown unit 'furlong'"):
        list(iter_frames(str(out)))


def test_recipe_in_formats_md(tmp_path, monkeypatch):
    """The in-house-code recipe of docs/formats.md writes a file neqdiag reads."""
    doc = open(os.path.join(os.path.dirname(__file__), "..", "..", "docs", "formats.md")).read()
    recipe = doc.split("### Recipe")[1].split("```python\n")[1].split("```")[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(recipe, "formats.md recipe", "exec"), {})
    frames = list(iter_frames("particles.h5"))
    assert [f.timestep for f in frames] == [0, 1000, 2000]
    assert frames[2].time == pytest.approx(2000 * 2.5e-6)
    assert frames[0].n_particles == 1000 and frames[0].periodic == (True, True, False)
    np.testing.assert_array_equal(frames[0].box, [[0, 0.06], [0, 0.006], [0, 0.08]])


def test_vtk_to_h5md_keeps_float32_precision_floor(tmp_path):
    """convert from VTK (float32) to H5MD: the quanta travel along, the values are the same."""
    from neqdiag.cli import main

    pvd = os.path.join(DATA, "vtk", "mfix", "PART.pvd")
    out = tmp_path / "p.h5"
    box = ["--box", "0", "0.02", "0", "0.01", "0", "0.04"]
    assert main(["convert", pvd, *box, "-o", str(out)]) == 0
    ref = list(iter_frames(pvd, box=[(0, 0.02), (0, 0.01), (0, 0.04)]))
    got = list(iter_frames(str(out)))
    # VTK has no timesteps (-1): H5MD needs steps, so they are numbered by frame; the times come along
    assert [a.timestep for a in got] == [0, 1, 2] and [b.timestep for b in ref] == [-1, -1, -1]
    for a, b in zip(got, ref):
        a.timestep = b.timestep
        _same(a, b)
        np.testing.assert_array_equal(a.attrs["velocity_quantum"], b.attrs["velocity_quantum"])


def test_round_trip_with_repeated_timesteps_and_changing_count(tmp_path):
    """Frames that share a timestep (a rerun appended to a dump) keep their own particles."""
    from neqdiag.io import iter_frames
    from neqdiag.io.h5md import write_h5md
    from neqdiag.io.lammps import write_lammps_dump
    from neqdiag.synthetic import Hole

    sc = Hole((6, 6, 1), 20)
    snaps = [sc.sample(seed=k) for k in range(3)]  # all at timestep 0, different particle counts
    assert len({s.n_particles for s in snaps}) > 1
    write_lammps_dump(tmp_path / "d.dump", snaps)
    write_h5md(tmp_path / "d.h5", iter_frames(tmp_path / "d.dump"))
    for a, b in zip(iter_frames(tmp_path / "d.dump"), iter_frames(tmp_path / "d.h5")):
        assert a.n_particles == b.n_particles
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)


def _two_frames(tmp_path):
    out = tmp_path / "two.h5"
    write_h5md(out, list(iter_frames(SORTED))[:2])
    return out


def _in_mm(out, ref, names, unitless):
    """``ref`` written to ``out`` as H5MD (SI, every dataset labelled), the values of particles/all's
    ``names`` rescaled to mm and labelled so, then the ``unitless`` one's unit attribute removed."""
    write_h5md(out, ref)
    with h5py.File(out, "r+") as f:
        g = f["particles/all"]
        for k in names:
            assert g[k].attrs["unit"] == "m", k
            g[k][...] = g[k][()] * 1e3
            g[k].attrs["unit"] = "mm"
        del g[unitless].attrs["unit"]
    return out


def test_box_edges_without_a_unit_take_the_unit_of_position(tmp_path):
    """Positions labelled mm, box edges in the same numbers without a unit: the box was read in the unit
    style's metres (1000 times too large, every particle in one cell of a 5 m grid, exit 0). It is now taken
    in the position's unit, with a warning; the frames equal those of the SI file."""
    ref = list(iter_frames(SORTED))[:2]
    # (its lower corner stays in m)
    out = _in_mm(tmp_path / "mm.h5", ref, ("position/value", "box/edges/value"), "box/edges/value")
    with pytest.warns(UserWarning, match=r"particles/all/box/edges has no unit attribute: taken in the unit of "
                                         r"position \('mm'\)"):
        got = list(iter_frames(str(out)))
    for a, b in zip(got, ref):
        # m -> mm -> m: two roundings of each value (relative 2**-52 apart at most)
        np.testing.assert_allclose(a.box, b.box, rtol=4.5e-16, atol=0)
        np.testing.assert_allclose(a.positions, b.positions, rtol=4.5e-16, atol=0)


def test_neqdiags_box_lengths_follow_their_unit(tmp_path):
    """neqdiag's box/neqdiag_lower and box/neqdiag_tilt of a sheared box, every length in mm with its unit: the
    tilt's unit was not read (a tilt 1000 times too large, refused as a box sheared past itself or shown
    so by info); its lower corner without a unit is taken in the position's, said by name."""
    ref = list(iter_frames(os.path.join(DATA, "lammps_extxyz", "sheared.dump")))[:2]
    assert np.any(ref[0].attrs["tilt"])
    out = _in_mm(tmp_path / "mm.h5", ref, ("position/value", "box/edges/value", "box/neqdiag_lower/value",
                                           "box/neqdiag_tilt/value"), "box/neqdiag_lower/value")
    with pytest.warns(UserWarning, match=r"particles/all/box/neqdiag_lower has no unit attribute: taken in the unit "
                                         r"of position"):
        got = list(iter_frames(str(out)))
    for a, b in zip(got, ref):
        # m -> mm -> m: two roundings of each value (relative 2**-52 apart at most)
        np.testing.assert_allclose(a.attrs["tilt"], b.attrs["tilt"], rtol=4.5e-16, atol=0)
        np.testing.assert_allclose(a.box, b.box, rtol=4.5e-16, atol=0)


def test_orthogonal_frames_of_a_sheared_run_keep_a_zero_tilt(tmp_path):
    """A shear started from rest (its step-0 box orthogonal: the dump reader gives it no tilt) and a tilt back at
    exactly 0 later: every frame gets a tilt sample, 0 in those, so that the reader gives each frame its own
    (probe: no sample at step 0, read back with the step-200 tilt and a warning; the later one would have
    kept the previous frame's)."""
    ref = list(iter_frames(os.path.join(DATA, "lammps_extxyz", "sheared.dump")))[:3]
    assert all(np.any(s.attrs["tilt"]) for s in ref)
    for s in (ref[0], ref[2]):
        s.attrs.pop("tilt")
        s.attrs.pop("tilt_rate", None)
    out = tmp_path / "t.h5"
    write_h5md(out, iter(ref))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = list(iter_frames(str(out)))
    assert [g.attrs.get("tilt", np.zeros(3)).tolist() for g in got] == [[0, 0, 0], ref[1].attrs["tilt"].tolist(),
                                                                         [0, 0, 0]]


def test_step_listing_more_samples_than_value_is_a_clear_error(tmp_path):
    """velocity/step names two samples, velocity/value holds one: an InputError naming both, not an IndexError
    (said as the element is opened, from the shapes, as for position: the step and value lengths differ)."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        el = f["particles/all/velocity"] if "all" in f["particles"] else next(iter(f["particles"].values()))["velocity"]
        first = el["value"][:1]
        del el["value"]
        el.create_dataset("value", data=first)
    with pytest.raises(NeqdiagError, match=r"two.h5: particles/all/velocity/step has shape \(2,\); expected \(1,\), "
                                           r"one step per sample of value$"):
        list(iter_frames(str(out)))


def test_frame_with_no_particle_and_no_stored_corner(tmp_path):
    """Every slot empty (id -1) and no neqdiag_lower: the frame reads as empty at the H5MD origin."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        g = next(iter(f["particles"].values()))
        ids = g["id/value"][()]
        ids[1] = -1
        del g["id/value"]
        g["id"].create_dataset("value", data=ids)
        if "neqdiag_lower" in g["box"]:
            del g["box/neqdiag_lower"]
    snaps = list(iter_frames(str(out)))
    assert snaps[1].n_particles == 0
    np.testing.assert_array_equal(snaps[1].box[:, 0], 0.0)


@pytest.mark.parametrize("compressed", [False, True])
def test_a_frame_never_written_without_fill_value_is_refused(tmp_path, compressed):
    """velocity/value re-made with fill time 'never' (HDF5 then returns whatever its buffer held where
    nothing was written) and only frame 0's chunk written: frame 0 reads as before, frame 1 is refused
    by name, never handed on as undefined numbers; with compression (HDF5 reads) and without (pread)."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        el = f["particles/all/velocity"] if "all" in f["particles"] else next(iter(f["particles"].values()))["velocity"]
        data = el["value"][()]
        del el["value"]
        dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        dcpl.set_chunk((1, *data.shape[1:]))
        dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)
        if compressed:
            dcpl.set_deflate(1)
        space = h5py.h5s.create_simple(data.shape, (h5py.h5s.UNLIMITED, *data.shape[1:]))
        h5py.h5d.create(el.id, b"value", h5py.h5t.py_create(data.dtype), space, dcpl=dcpl)
        el["value"][0] = data[0]  # frame 1's chunk is never written
    ref = next(iter_frames(SORTED))
    frames = iter_frames(str(out))
    first = next(frames)
    np.testing.assert_array_equal(first.velocities, ref.velocities)
    with pytest.raises(NeqdiagError, match=r"velocity/value: sample 1 lies \(in part\) in a chunk that was never "
                                           r"written, and the dataset defines no fill value of its own"):
        next(frames)


@pytest.mark.parametrize("compressed", [False, True])
def test_padding_slots_never_written_are_not_refused(tmp_path, compressed):
    """Frame 1 holds half the particles (ids -1 in the other slots) and only the live slots' velocity
    chunk was written (fill time 'never'): the slots read are all written, so the frame reads, the same
    with compression (HDF5 reads) as without (pread); only a chunk the frame needs is refused."""
    out = tmp_path / "pad.h5"
    write_h5md(out, list(iter_frames(SORTED))[:2])
    with h5py.File(out, "r+") as f:
        g = next(iter(f["particles"].values()))
        ids = g["id/value"][()]
        half = ids.shape[1] // 2
        ids[1, half:] = -1
        del g["id/value"]
        g["id"].create_dataset("value", data=ids)
        el = g["velocity"]
        data = el["value"][()]
        del el["value"]
        dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        dcpl.set_chunk((1, half, *data.shape[2:]))
        dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)
        if compressed:
            dcpl.set_deflate(1)
        space = h5py.h5s.create_simple(data.shape, (h5py.h5s.UNLIMITED, *data.shape[1:]))
        h5py.h5d.create(el.id, b"value", h5py.h5t.py_create(data.dtype), space, dcpl=dcpl)
        el["value"][0] = data[0]
        el["value"][1, :half] = data[1, :half]  # the live particles' slots; the padding's never
    snaps = list(iter_frames(str(out)))
    assert [s.n_particles for s in snaps] == [ids.shape[1], half]
    np.testing.assert_array_equal(snaps[1].velocities, next(iter(iter_frames(SORTED, frames="1"))).velocities[:half])


def _periodic_file(tmp_path, pos, name):
    """A one-frame H5MD file from write_h5md, box [0, 0.04]^3 periodic, its stored lower corner removed
    (files of other tools have none) and the positions replaced."""
    import neqdiag as nd

    rng = np.random.default_rng(8)
    s = nd.Snapshot(np.mod(pos, 0.04), rng.normal(0, 0.1, pos.shape), 1e-3, [[0, 0.04]] * 3, (True,) * 3)
    out = tmp_path / name
    write_h5md(out, [s])
    with h5py.File(out, "r+") as f:
        g = next(iter(f["particles"].values()))
        del g["box/neqdiag_lower"]
        g["position/value"][0] = pos
    return out, s


@pytest.mark.parametrize("unwrapped, warns", [(False, False), (True, True)])
def test_periodic_positions_outside_the_box_keep_the_origin(tmp_path, unwrapped, warns):
    """No stored origin and a periodic axis: a centre 1e-4 m below 0 (drift before re-wrapping) or
    particles a whole box length out (unwrapped coordinates) keep the box at [0, L] and are wrapped into
    it (the particles' minimum was taken as the origin, which moved every cell boundary: a 4.6 % eps_s
    error on 4^3 cells); only the second, which no drift explains, warns."""
    import warnings

    import neqdiag as nd

    rng = np.random.default_rng(9)
    pos = rng.uniform(0.001, 0.039, (2000, 3))
    if unwrapped:
        pos[:5, 0] -= 0.04  # a box length below
    else:
        pos[:5, 0] = -1e-4  # a tenth of a diameter below the face
    out, wrapped = _periodic_file(tmp_path, pos, "p.h5")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (s,) = list(iter_frames(str(out)))
    said = [str(w.message) for w in caught if "box origin" in str(w.message)]
    assert bool(said) == warns and (not warns or "unwrapped coordinates" in said[0])
    np.testing.assert_array_equal(s.box, [[0, 0.04]] * 3)
    grid = nd.Grid.from_box(s.box, (4, 4, 4), s.periodic)
    got, ref = bin_particles(s, grid), bin_particles(wrapped, grid)
    np.testing.assert_array_equal(got["count"].values, ref["count"].values)
    np.testing.assert_allclose(got["eps_s"].values, ref["eps_s"].values, rtol=1e-12)


def test_a_file_without_box_edges_takes_the_given_box(tmp_path):
    """MDAnalysis writes no edges for a system without a box (boundary 'none'): --box gives it (and the
    error says so); a file that has edges keeps them, with a warning that --box is not used."""
    out = _two_frames(tmp_path)
    ref = list(iter_frames(str(out)))
    with h5py.File(out, "r+") as f:
        g = next(iter(f["particles"].values()))
        del g["box/edges"]
        if "neqdiag_lower" in g["box"]:
            del g["box/neqdiag_lower"]
        g["box"].attrs["boundary"] = ["none", "none", "none"]
    with pytest.raises(NeqdiagError, match=r"box has no 'edges' \(give the box: --box XLO XHI"):
        list(iter_frames(str(out)))
    box = ref[0].box.tolist()
    got = list(iter_frames(str(out), box=box))
    assert len(got) == 2 and got[0].periodic == (False, False, False)
    np.testing.assert_array_equal(got[0].box, ref[0].box)
    np.testing.assert_array_equal(got[1].positions, ref[1].positions)
    with pytest.warns(UserWarning, match="the file gives its box .*: --box is not used along the periodic x y z"):
        list(iter_frames(str(_two_frames(tmp_path / "k")), box=[[0, 1]] * 3))


def test_a_particle_group_is_chosen_by_name(tmp_path):
    """Two groups and no 'all' (grains and walls): the error names them and --group (group=) picks one."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        name = next(iter(f["particles"]))
        f.move(f"particles/{name}", "particles/grains")
        f.copy("particles/grains", "particles/walls")
    with pytest.raises(NeqdiagError,
                       match=r"the file has several particle groups \(grains walls\): pick one with --group"):
        list(iter_frames(str(out)))
    assert len(list(iter_frames(str(out), group="walls"))) == 2


def test_the_group_all_beside_others_is_read_with_a_warning(tmp_path):
    """Groups 'all' and 'big' without --group: 'all' (H5MD's group of every particle) is read, as before, but
    the group left out is named (it was dropped without a word: a file of two disjoint materials lost one)."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        name = next(iter(f["particles"]))
        if name != "all":
            f.move(f"particles/{name}", "particles/all")
        f.copy("particles/all", "particles/big")
    with pytest.warns(UserWarning, match=r"particles/all is read; the file also has the particle groups big, not read "
                                         r"\(--group picks another\)"):
        assert len(list(iter_frames(str(out)))) == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # named: no warning
        assert len(list(iter_frames(str(out), group="all"))) == 2


def test_a_repeated_particle_id_is_refused(tmp_path):
    """As in text dumps (the docs list it among the errors): a file whose frame names one id twice."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        ids = next(iter(f["particles"].values()))["id/value"]
        row = ids[1]
        row[5] = row[2]
        ids[1] = row
    frames = iter_frames(str(out))
    next(frames)
    with pytest.raises(NeqdiagError, match=rf"two.h5, frame 1: particles/\w+/id: particle id {row[2]} twice "
                                           r"\(entries 2 and 5\)"):
        next(frames)


def test_decreasing_steps_warn_and_a_missing_time_is_said_for_h5md(tmp_path):
    """H5MD requires increasing steps: a file with them out of order is analysed in its order, with a
    warning. Without a time dataset, --time-range says what an H5MD file needs (the advice was the text
    dump's ITEM: TIME or --dt, which H5MD refuses)."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        pos = next(iter(f["particles"].values()))["position"]
        pos["step"][...] = pos["step"][()][::-1]
        del pos["time"]
    with pytest.warns(UserWarning, match=r"position/step decreases \(\d+ then \d+ at sample 1; H5MD requires"):
        assert len(list(iter_frames(str(out)))) == 2
    with pytest.raises(NeqdiagError, match="has no time; --time-range needs a time dataset in the position "
                                           "element; or select frames by number: --frames START:STOP"):
        list(iter_frames(str(out), time_range=(0, 1)))


def test_nan_positions_are_refused_without_a_box_guess_first(tmp_path):
    """Padding with NaN but no id element: the error names the NaN; no 'do not fit [0, L]' warnings about
    an origin guessed from NaN extremes come before it."""
    import warnings

    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        g = next(iter(f["particles"].values()))
        del g["box/neqdiag_lower"]
        v = g["position/value"][0]
        v[3] = np.nan
        g["position/value"][0] = v
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(NeqdiagError, match="frame 0: non-finite positions"):
            list(iter_frames(str(out)))
    assert not [w for w in caught if "box origin" in str(w.message)]


def _to_fixed_interval(path, time_unit="s", time_scale=1.0):
    """Rewrite every element's step and time lists as H5MD 1.1 fixed intervals (a scalar increment with an
    ``offset`` attribute), as a writer sampling at a constant rate may store them; returns the steps and times
    the lists held. The times are written in ``time_unit`` (``time_scale`` of them to a second)."""
    held = None
    with h5py.File(path, "r+") as f:
        groups = []
        f["particles"].visititems(lambda name, obj: groups.append(obj) if isinstance(obj, h5py.Group)
                                  and "step" in obj else None)
        for el in groups:
            steps, times = el["step"][()], el["time"][()]
            assert len(steps) > 1 and np.all(np.diff(steps) == steps[1] - steps[0])  # a regular file to start
            held = held or (steps, times)
            for name, first, inc in (("step", steps[0], steps[1] - steps[0]),
                                     ("time", times[0] / time_scale, (times[1] - times[0]) / time_scale)):
                del el[name]
                el[name] = inc
                el[name].attrs["offset"] = first
            el["time"].attrs["unit"] = time_unit
    return held


def test_fixed_interval_steps_and_times_read_as_the_lists(tmp_path):
    """H5MD 1.1 (proposal 100) lets step and time be scalars, the sampling then being regular: sample i is at
    offset + i * increment. Such a file reads as the one that lists them (it was refused: 'step has shape ()')."""
    out = tmp_path / "regular.h5"
    ref = list(iter_frames(SORTED))[:4]
    steps = [s.timestep for s in ref]
    assert len(set(np.diff(steps))) == 1  # the shear dump is sampled regularly
    write_h5md(out, iter(ref))
    with h5py.File(out, "r+") as f:  # times every 1 ms from 0.5 s (the dump has none)
        f["particles"].visititems(lambda name, obj: obj["time"].__setitem__(
            Ellipsis, 0.5 + 1e-3 * np.arange(len(ref))) if isinstance(obj, h5py.Group) and "time" in obj else None)
    listed = list(iter_frames(str(out)))
    lists = _to_fixed_interval(out, time_unit="ms", time_scale=1e-3)
    got = list(iter_frames(str(out)))
    assert [s.timestep for s in got] == [int(x) for x in lists[0]] == steps
    for a, b in zip(got, listed):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
        np.testing.assert_array_equal(a.box, b.box)
        assert a.timestep == b.timestep
        # the time from offset + i * increment in ms, converted: equal to the listed time to rounding
        # (a few ulp: one product, one sum and the ms factor)
        assert a.time == pytest.approx(b.time, rel=1e-14)
    assert got[-1].time == pytest.approx(0.503, rel=1e-14)


def _no_offset(step, increment):
    del step.attrs["offset"]
    step[()] = increment


def test_fixed_interval_without_offset_starts_at_zero(tmp_path):
    """No offset attribute: the first sample is at step 0 (H5MD 1.1)."""
    out = _two_frames(tmp_path)
    _to_fixed_interval(out)
    with h5py.File(out, "r+") as f:
        f["particles"].visititems(lambda name, obj: _no_offset(obj["step"], 250) if isinstance(obj, h5py.Group)
                                  and "step" in obj else None)
    assert [s.timestep for s in iter_frames(str(out))] == [0, 250]


def test_fixed_interval_that_is_not_a_number_is_a_clear_error(tmp_path):
    out = _two_frames(tmp_path)
    _to_fixed_interval(out)
    with h5py.File(out, "r+") as f:
        f["particles/all/position/step"].attrs["offset"] = "later"
    with pytest.raises(NeqdiagError, match=r"position/step is a scalar \(a fixed sampling interval, H5MD 1.1\) "
                                           r"but it or its offset attribute is not a number"):
        list(iter_frames(str(out)))


def _replace(ds_parent, name, data, **kw):
    attrs = dict(ds_parent[name].attrs)
    del ds_parent[name]
    new = ds_parent.create_dataset(name, data=data, **kw)
    new.attrs.update(attrs)
    return new


def test_the_id_fill_value_marks_empty_slots(tmp_path):
    """H5MD: "when the identifier of a particle is equal to this user-defined value [the fill value of
    id/value], the particle is considered non-existing". With 2147483647 as that value, the slot was read
    as a phantom particle at the origin; with 0, a valid file was refused ('particle id 0 twice')."""
    for fill in (np.iinfo(np.int64).max, 0):
        out = _two_frames(tmp_path)
        with h5py.File(out, "r+") as f:
            el = f["particles/all/id"]
            ids = el["value"][()] + (1 if fill == 0 else 0)  # ids from 1 where 0 marks an empty slot
            ids[1, -3:] = fill
            _replace(el, "value", ids, fillvalue=fill)
        got = list(iter_frames(str(out)))
        assert [s.n_particles for s in got] == [300, 297]
        assert fill not in got[1].ids


def test_integral_float_steps_are_steps_and_others_are_refused(tmp_path):
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        steps = f["particles/all/position/step"][()]
        _replace(f["particles/all/position"], "step", steps.astype(float))
    assert [s.timestep for s in iter_frames(str(out))] == [int(x) for x in steps]
    with h5py.File(out, "r+") as f:
        _replace(f["particles/all/position"], "step", np.array([0.0, 0.5]))
    # frame 1 took frame 0's velocities: both truncated to step 0
    with pytest.raises(NeqdiagError, match=r"position/step holds 0.5, not an integer step"):
        list(iter_frames(str(out)))


def test_velocity_quantum_in_its_own_unit(tmp_path):
    """neqdiag_velocity_quantum's unit attribute is applied, as the velocities' is (it was read as m/s
    whatever it said): quanta stored in mm/s give the same floor as the same quanta in m/s."""
    out = _two_frames(tmp_path)
    ref = next(iter_frames(str(out))).attrs["velocity_quantum"]
    assert np.all(ref > 0)  # the float32 velocities' quanta, so that the comparison below can fail
    with h5py.File(out, "r+") as f:
        el = f["particles/all/neqdiag_velocity_quantum"]
        v = _replace(el, "value", el["value"][()] * 1024.0)  # a power of two: the product is exact
        v.attrs["unit"] = "mm s-1"  # 1e-3 m/s: 1024 of them is 1.024 m/s (so ref * 1.024 expected)
    got = next(iter_frames(str(out))).attrs["velocity_quantum"]
    np.testing.assert_allclose(got, ref * 1.024, rtol=1e-15)  # one rounding of the product by 1e-3


def test_integer_velocities_resolve_one_unit(tmp_path):
    """Velocities stored as integers (mm/s): their precision floor is one unit each (it was ~1e-17 m/s)."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        el = f["particles/all/velocity"]
        v = _replace(el, "value", np.round(el["value"][()] * 1000).astype(np.int32))
        v.attrs["unit"] = "mm s-1"
        del f["particles/all/neqdiag_velocity_quantum"]
    s = next(iter_frames(str(out)))
    np.testing.assert_array_equal(s.attrs["velocity_quantum"], np.full((300, 3), 1e-3))


@pytest.mark.parametrize("edit, message", [
    (lambda f: f["particles/all"].__setitem__("velocity2", h5py.SoftLink("/nowhere")) or
     f["particles/all"].move("velocity", "v_old") or f["particles/all"].move("velocity2", "velocity"),
     r"/particles/all/velocity cannot be opened .*: a link to an object or a file that is not there\?"),
    (lambda f: f.__delitem__("particles") or f.create_dataset("particles", data=1),
     r"not an H5MD file: 'particles' is not a group"),
    (lambda f: f["particles"].move("all", "old") or f["particles"].create_dataset("all", data=1),
     r"particles/all is a dataset; expected a particle group"),
])
def test_broken_structure_is_a_clear_error(tmp_path, edit, message):
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        edit(f)
    with pytest.raises(NeqdiagError, match=message):
        list(iter_frames(str(out)))


def test_a_new_major_version_is_said(tmp_path):
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        f["h5md"].attrs["version"] = np.array([2, 0], dtype=np.int32)
    with pytest.warns(UserWarning, match=r"H5MD version 2.0: read as H5MD 1.x"):
        assert len(list(iter_frames(str(out)))) == 2


def test_placeholder_edges_of_a_non_periodic_axis(tmp_path):
    """H5MD: where boundary is 'none', "the corresponding values of edges serve as placeholders". A 0 there
    (no length) was refused even with --box: now the particles' extent (widened by a radius) with a warning,
    and --box sets those axes, while the periodic ones keep the file's edges."""
    out = _two_frames(tmp_path)
    ref = list(iter_frames(str(out)))
    with h5py.File(out, "r+") as f:
        box = f["particles/all/box"]
        box.attrs["boundary"] = np.array([b"periodic", b"periodic", b"none"])
        edges = box["edges/value"][()]
        edges[:, 2] = 0.0
        box["edges/value"][...] = edges
        del box["neqdiag_lower"]
    with pytest.warns(UserWarning, match=r"box edges along the non-periodic z are placeholders \(boundary 'none'\)"):
        got = list(iter_frames(str(out)))
    for g, r in zip(got, ref):
        z, rad = r.positions[:, 2], r.diameters.max() / 2
        np.testing.assert_allclose(g.box[2], [z.min() - rad, z.max() + rad], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(g.box[:2], r.box[:2])
        np.testing.assert_array_equal(g.positions, r.positions)
    given = [[0, 1], [0, 1], [-0.001, 0.006]]  # x, y: the file's periodic box holds; z: --box
    with pytest.warns(UserWarning, match="--box is not used along the periodic x y"):
        got = list(iter_frames(str(out), box=given))
    np.testing.assert_array_equal(got[0].box[2], given[2])
    np.testing.assert_array_equal(got[0].box[:2], ref[0].box[:2])


def test_one_configuration_as_time_independent_elements(tmp_path):
    """H5MD lets every element be time-independent (a plain dataset): position [N][3], velocity, diameter and
    box edges as datasets are one configuration, read as one frame at step 0 (it was refused)."""
    out = _two_frames(tmp_path)
    ref = list(iter_frames(str(out)))[0]
    with h5py.File(out, "r+") as f:
        g = f["particles/all"]
        for name in ("position", "velocity", "diameter", "id", "species", "mass", "neqdiag_velocity_quantum"):
            if name in g:
                first, unit = g[name]["value"][0], g[name]["value"].attrs.get("unit")
                del g[name]
                g[name] = first
                if unit is not None:
                    g[name].attrs["unit"] = unit
        for name in ("edges", "neqdiag_tilt"):
            if name in g["box"]:
                first = g["box"][name]["value"][0]
                del g["box"][name]
                g["box"][name] = first
        del g["box/neqdiag_lower"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every element of the one configuration found, none guessed
        got = list(iter_frames(str(out)))
    assert len(got) == 1 and got[0].timestep == 0 and np.isnan(got[0].time)
    for name in ("positions", "velocities", "diameters", "ids", "box"):
        np.testing.assert_array_equal(getattr(got[0], name), getattr(ref, name), err_msg=name)


def test_box_sampled_after_the_first_frame_is_said(tmp_path):
    """Box edges whose first sample comes after the first position frame: that frame takes the first box,
    with a warning (it was taken silently)."""
    out = _two_frames(tmp_path)
    with h5py.File(out, "r+") as f:
        st = f["particles/all/box/edges/step"]
        first = int(f["particles/all/position/step"][0])
        st[...] = st[()] + 1
    with pytest.warns(UserWarning, match=rf"box/edges has no sample at or before step {first} \(its first is at "
                                         rf"step {first + 1}\): taking that first one"):
        assert len(list(iter_frames(str(out)))) == 2


def test_writer_keeps_the_lammps_boundary_flags_and_says_when_they_change(tmp_path):
    """box/neqdiag_boundary holds the flags the snapshots were read with (one set per group: the first frame's,
    as the analysis of the dump takes them); flags that change later are said; snapshots without flags (VTK,
    tables) write none, and read back without attrs['boundary']."""
    from neqdiag.snapshot import Snapshot

    def snap(flags, step):
        attrs = {} if flags is None else {"boundary": flags}
        return Snapshot(positions=[[0.5, 0.5, 0.5]], velocities=[[0, 0, 0]], diameters=0.1, box=[[0, 1]] * 3,
                        periodic=(True, True, False), timestep=step, source=f"run.dump, frame {step}", attrs=attrs)

    path = tmp_path / "b.h5"
    with pytest.warns(UserWarning, match=r"run.dump, frame 1: boundary flags pp pp fm differ from the first frame's "
                      r"pp pp ff: H5MD stores one set per group, box/neqdiag_boundary keeps the first frame's"):
        write_h5md(path, [snap("pp pp ff", 0), snap("pp pp fm", 1)])
    with h5py.File(path) as f:
        assert f["particles/all/box"].attrs["neqdiag_boundary"].tolist() == [b"pp", b"pp", b"ff"]
    assert [s.attrs["boundary"] for s in iter_frames(str(path))] == ["pp pp ff"] * 2
    write_h5md(path, [snap(None, 0), snap("pp pp pp", 1)])  # no flags at first; later ones disagree with periodic
    with h5py.File(path) as f:
        assert "neqdiag_boundary" not in f["particles/all/box"].attrs
    assert ["boundary" in s.attrs for s in iter_frames(str(path))] == [False, False]


def test_dt_gives_times_to_frames_the_file_has_none_for(tmp_path):
    """A file converted from a LIGGGHTS dump (steps, no times) has time NaN in every frame: --dt was refused for
    it ('do not apply to h5md files'), and in a batch beside a dump it was dropped for it without a word (a
    probe): its frames kept no time. As for the dump, time = step x dt; a dt against the file's own times is
    said once and the file's are kept."""
    bed = os.path.join(DATA, "..", "..", "data", "bed", "dump.bed.liggghts")
    out = tmp_path / "bed.h5"
    write_h5md(out, iter_frames(bed))
    plain = list(iter_frames(str(out)))
    assert all(np.isnan(s.time) for s in plain)
    timed = list(iter_frames(str(out), dt=2.5e-6))
    ref = list(iter_frames(bed, dt=2.5e-6))
    assert [s.time for s in timed] == [s.time for s in ref] and [s.timestep for s in timed] == [s.timestep for s in ref]
    write_h5md(tmp_path / "timed.h5", iter(ref))
    with pytest.warns(UserWarning, match=r"timed.h5: --dt 1e-06 s is not used for the times the file gives "
                                         r"\(particles/all/position/time, 2.5e-06 s a step\)"):
        got = list(iter_frames(str(tmp_path / "timed.h5"), dt=1e-6))
    assert [s.time for s in got] == [s.time for s in ref]
