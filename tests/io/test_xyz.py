"""XYZ and extended XYZ files (OVITO's, ASE's and GPUMD's exporters, LAMMPS ``dump xyz``, in-house codes)."""

import gzip
import json
import os
import warnings

import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import get_reader, iter_frames, open_dump

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
SORTED = os.path.join(DATA, "lammps", "dump.shear.sorted.lammps")

EXT = ('Lattice="{lx} 0 0 0 {ly} 0 0 0 {lz}" Origin="{ox} {oy} {oz}" pbc="T T F" Properties={props} Time={t} '
       'Timestep={step}')


def _write(path, frames, text=None):
    """Write ``frames`` (a list of (comment, lines)) as an XYZ file; returns its name."""
    with open(path, "w") as fh:
        for comment, lines in frames:
            fh.write(f"{len(lines)}\n{comment}\n" + "".join(ln + "\n" for ln in lines))
    return str(path)


def _small(tmp_path, name="s.xyz"):
    """One frame of three particles with known values (cgs: the tests read it with --units cgs)."""
    props = "species:S:1:id:I:1:pos:R:3:velo:R:3:radius:R:1:mass:R:1:omega:R:3:force:R:3:fixed:L:1"
    comment = EXT.format(lx=10, ly=20, lz=30, ox=-1, oy=-2, oz=-3, props=props, t=0.5, step=120)
    lines = ["glass 7 1 2 3 0.5 -0.25 1.5 0.5 2 1 2 3 9 9 9 T",
             "Fe 3 4 5 6 1.5 0.25 -0.5 0.25 1 4 5 6 9 9 9 F",
             "glass 9 7 8 9 2.5 0 0.125 0.5 2 7 8 9 9 9 9 T"]
    return _write(tmp_path / name, [(comment, lines)])


def test_extended_xyz_values_in_si_from_cgs(tmp_path):
    path = _small(tmp_path)
    assert get_reader(path).format == "xyz"
    (s,) = list(iter_frames(path, units="cgs"))
    # cgs to SI: cm -> m (0.01), g -> kg (0.001), s -> s; products of exact decimals: to rounding only
    np.testing.assert_allclose(s.positions, 0.01 * np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]]), rtol=1e-15)
    np.testing.assert_allclose(s.velocities, 0.01 * np.array([[0.5, -0.25, 1.5], [1.5, 0.25, -0.5],
                                                              [2.5, 0, 0.125]]), rtol=1e-15)
    np.testing.assert_allclose(s.diameters, 0.01 * np.array([1.0, 0.5, 1.0]), rtol=1e-15)
    np.testing.assert_allclose(s.masses, 0.001 * np.array([2, 1, 2]), rtol=1e-15)
    np.testing.assert_allclose(s.omegas, [[1, 2, 3], [4, 5, 6], [7, 8, 9]], rtol=1e-15)  # rad/s: the time is s
    # the box: Origin .. Origin + the Lattice's diagonal, in m
    np.testing.assert_allclose(s.box, 0.01 * np.array([[-1, 9], [-2, 18], [-3, 27]]), rtol=1e-15)
    assert s.periodic == (True, True, False) and s.time == 0.5 and s.timestep == 120
    assert s.ids.tolist() == [7, 3, 9] and s.ids.dtype == np.int64
    assert s.attrs["types"].tolist() == [1, 2, 1] and s.attrs["species"] == {"glass": 1, "Fe": 2}


def test_printed_velocities_get_their_precision_floor(tmp_path):
    """Velocities printed with %.6g: each gets the unit of its 6th significant digit, in SI (--units cgs)."""
    rng = np.random.default_rng(1)
    vel = rng.normal(0, 1, (200, 3))
    lines = [f"A {k} {k} {k} " + " ".join(f"{v:.6g}" for v in row) + " 0.1" for k, row in enumerate(vel)]
    path = _write(tmp_path / "p.xyz", [('Lattice="500 0 0 0 500 0 0 0 500" Properties=species:S:1:pos:R:3:'
                                        'velo:R:3:radius:R:1', lines)])
    (s,) = list(iter_frames(path, units="cgs"))
    assert s.attrs["printed_precision"] == {"vx": "%.6g", "vy": "%.6g", "vz": "%.6g"}
    v, q = np.abs(s.velocities), s.attrs["velocity_quantum"]
    # the quantum is 10^(floor(log10 |v|) - 5) in cm/s, times 0.01 m/s: the nearest doubles of two powers of
    # ten and their product against the test's own power: 2 ulp (4.4e-16)
    np.testing.assert_allclose(q, 0.01 * 10.0 ** (np.floor(np.log10(v / 0.01)) - 5), rtol=4.5e-16)


def test_ovito_export_reads_back():
    """A file written by OVITO's own exporter (export_file(..., 'xyz', columns=...), by
    tests/data/ovito/make_ovito_xyz.py), with its Origin and named particle types; its particles are numpy
    draws the test makes again."""
    rng = np.random.default_rng(3)  # as make_ovito_xyz.particles()
    pos, vel = rng.uniform(0, 1, (50, 3)), rng.normal(0, 1, (50, 3))
    path = os.path.join(DATA, "ovito", "ovito.xyz")
    (s,) = list(iter_frames(path))
    # OVITO prints 10 significant digits, and no more than 10 decimals (0.0091747209): a value is off by at
    # most half a unit of its 10th significant digit (5e-10 relative) or of the 10th decimal (5e-11)
    np.testing.assert_allclose(s.positions, pos, rtol=5e-10, atol=5e-11)
    np.testing.assert_allclose(s.velocities, vel, rtol=5e-10, atol=5e-11)
    np.testing.assert_allclose(s.box, [[-0.5, 1.5], [-1.0, 2.0], [0.25, 4.25]], rtol=1e-15)
    assert s.periodic == (True, False, True) and s.timestep == 2000
    assert s.ids.tolist() == list(range(100, 150))
    assert s.attrs["species"] == {"steel": 1, "glass": 2}  # the order of first appearance: particle 0 is steel
    assert s.attrs["types"].tolist() == [1 if k % 3 == 0 else 2 for k in range(50)]


def test_ase_momenta_and_masses_give_velocities(tmp_path):
    """ASE's extxyz writer (ase.io.extxyz.write_xyz) stores Atoms.arrays under their own names, so
    Atoms.set_momenta() gives a 'momenta' property and explicit masses 'masses' (only positions, numbers
    and symbols are renamed), reals as '%16.8f', species as '%-2s': the velocities are momenta / masses,
    their quanta those of the momenta divided alike (the masses here are exact: see the next tests)."""
    comment = ('Lattice="4.0 0.0 0.0 0.0 4.0 0.0 0.0 0.0 4.0" Properties=species:S:1:pos:R:3:masses:R:1:'
               'momenta:R:3 pbc="T T T"')
    rows = [(0, 0, 0, 2, 1, -2, 4), (2, 2, 0, 4, 2, 0.5, -1)]
    lines = ["%-2s" % "Cu" + " " + " ".join("%16.8f" % v for v in row) for row in rows]
    path = _write(tmp_path / "ase.extxyz", [(comment, lines)])
    (s,) = list(iter_frames(path, diameter=0.5))
    np.testing.assert_array_equal(s.velocities, [[0.5, -1.0, 2.0], [0.5, 0.125, -0.25]])  # exact halvings
    np.testing.assert_array_equal(s.masses, [2.0, 4.0])
    # the masses 2.00000000 and 4.00000000 are exact (every one ends in a 0): the momenta's quanta alone
    np.testing.assert_array_equal(s.attrs["velocity_quantum"], [[0.5e-8] * 3, [0.25e-8] * 3])
    assert s.attrs["printed_precision"] == {"vx": "%.8f", "vy": "%.8f", "vz": "%.8f"}
    no_mass = _write(tmp_path / "m.xyz", [(comment.replace("masses:R:1:", ""),
                                           [" ".join(ln.split()[:4] + ln.split()[5:]) for ln in lines])])
    with pytest.raises(NeqdiagError, match=r"m.xyz, frame 0, line 2: missing velocities: momenta without masses"):
        list(iter_frames(no_mass, diameter=0.5))


def test_ase_masses_rounding_is_in_the_theta_floor(tmp_path):
    """A plug flow (u = 3 m/s, sigma = 0.01 m/s) of 0.8-1.2 mm glass grains written as ASE writes momenta
    and masses ('%16.8f'): a mass of ~1e-6 kg keeps 2-3 digits, and v = p / m inherits its rounding times
    |v|, which here outweighs theta. The precision floor must account for that excess (before, it held the
    momenta's rounding alone: ~5 % of theta against an excess of 25-50 %).

    The excess theta_read - theta_true is the mean squared rounding error of the velocities (plus a cross
    term of relative size ~2 / sqrt(N)); each rounding is uniform over its quantum (the values span
    hundreds of quanta), so its mean square is the floor's sum of q^2 / 12 within the sampling error of a
    mean of N = 4000 such squares (sqrt(0.8 / N) ~ 1.4 %): the ratio lies within 0.85-1.15."""
    from neqdiag.io.precision import theta_floor

    rng = np.random.default_rng(7)
    n = 4000
    d = rng.uniform(0.8e-3, 1.2e-3, n)
    m = 2500.0 * np.pi * d**3 / 6
    v = np.array([3.0, 0.0, 0.0]) + rng.normal(0.0, 0.01, (n, 3))
    pos = rng.uniform(0.0, 0.05, (n, 3))
    comment = ('Lattice="0.05 0.0 0.0 0.0 0.05 0.0 0.0 0.0 0.05" Properties=species:S:1:pos:R:3:masses:R:1:'
               'momenta:R:3:radii:R:1 pbc="T T T"')
    lines = ["%-2s" % "Si" + " " + " ".join("%16.8f" % x for x in (*pos[i], m[i], *(m[i] * v[i]), d[i] / 2))
             for i in range(n)]
    path = _write(tmp_path / "plug.extxyz", [(comment, lines)])
    (s,) = list(iter_frames(path))
    theta_true = np.mean(np.var(v, axis=0))
    theta_read = np.mean(np.var(s.velocities, axis=0))
    floor = float(theta_floor(s.attrs["velocity_quantum"], np.zeros(n, dtype=np.int64), 1)[0])
    assert theta_read > 1.2 * theta_true  # the case is the one meant: rounding adds a fifth or more
    assert 0.85 < floor / (theta_read - theta_true) < 1.15


@pytest.mark.parametrize("mass_fmt", ["%g", "%r", "%16.8f"])
def test_exact_printed_masses_add_no_rounding_to_the_floor(tmp_path, mass_fmt):
    """Masses of 1 (reduced units) printed '1' (%g, OVITO's %.10g), '1.0' (Python's repr) or '1.00000000'
    (ASE) are exact: the masses' term must not enter the floor (with '1' read as one significant digit it
    made the quantum |v| itself and flagged every cell theta_unresolved). The floor is then the momenta's
    alone, q_p / m = 1e-8 (their '%16.8f')."""
    rng = np.random.default_rng(5)
    n = 50
    comment = ('Lattice="1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0" Properties=species:S:1:pos:R:3:masses:R:1:'
               'momenta:R:3 pbc="T T T"')
    pos, p = rng.uniform(0, 1, (n, 3)), 3.0 + rng.normal(0, 0.1, (n, 3))
    lines = ["%-2s" % "Ar" + " " + " ".join("%16.8f" % x for x in pos[i]) + " " + (mass_fmt % 1.0) + " "
             + " ".join("%16.8f" % x for x in p[i]) for i in range(n)]
    path = _write(tmp_path / "m.extxyz", [(comment, lines)])
    (s,) = list(iter_frames(path, diameter=0.05))
    np.testing.assert_array_equal(s.attrs["velocity_quantum"], np.full((n, 3), 1e-8))
    assert "mass" not in s.attrs["printed_precision"]


def test_momenta_with_masses_from_type_density_read_without_a_mass_column(tmp_path):
    """Momenta whose masses come from --type-density (no mass column): the floor's masses' term has no
    column to read (it raised KeyError: 'mass' where velocities were not required, as in neqdiag info)."""
    comment = 'Lattice="1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0" Properties=species:S:1:pos:R:3:momenta:R:3 pbc="T T T"'
    lines = ["Ar 0.1 0.2 0.3 1.0 2.0 3.0", "Ar 0.5 0.5 0.5 0.5 0.25 0.125"]
    path = _write(tmp_path / "m.extxyz", [(comment, lines)])
    (s,) = list(iter_frames(path, type_diameter={"Ar": 0.1}, type_density={"Ar": 1000.0}, need_velocity=False))
    m = 1000.0 * np.pi * 0.1**3 / 6
    np.testing.assert_allclose(s.velocities, [[1 / m, 2 / m, 3 / m], [0.5 / m, 0.25 / m, 0.125 / m]], rtol=1e-15)


def test_plain_xyz_from_lammps_dump_xyz(tmp_path):
    """LAMMPS 'dump xyz' writes 'type x y z' and the comment 'Atoms. Timestep: N': positions and types,
    no velocities (refused where they are needed), no box (the bounding box, with a warning) and no sizes."""
    frames = [(f"Atoms. Timestep: {step}", ["1 0.0 0.0 0.0", "2 1.0 1.0 1.0", "1 2.0 0.5 1.0"])
              for step in (0, 100)]
    frames.append(("free text, time=unknown", ["1 0.0 0.0 0.0"]))  # a plain comment is not key=value pairs
    path = _write(tmp_path / "dump.xyz", frames)
    with pytest.raises(NeqdiagError, match=r"dump.xyz, frame 0, line 2: missing velocities: a plain XYZ file "
                                           r"\(no Properties in its comment line\) holds species and positions only"):
        list(iter_frames(path, diameter=0.1))
    with pytest.warns(UserWarning, match=r"dump.xyz: the file carries no box"):
        got = list(iter_frames(path, need_velocity=False, diameter=0.1, dt=1e-4))
    assert [g.timestep for g in got] == [0, 100, -1] and [g.time for g in got][:2] == [0.0, 0.01]
    assert np.isnan(got[2].time)
    assert got[0].attrs["types"].tolist() == [1, 2, 1] and "species" not in got[0].attrs
    np.testing.assert_array_equal(got[0].velocities, 0.0)
    np.testing.assert_array_equal(got[0].box, [[-0.05, 2.05], [-0.05, 1.05], [-0.05, 1.05]])
    (s,) = list(iter_frames(path, need_velocity=False, type_diameter={1: 0.1, 2: 0.2}, frames="1",
                            box=[[0, 3], [0, 3], [0, 3]], periodic=(True, True, True)))
    np.testing.assert_array_equal(s.diameters, [0.1, 0.2, 0.1])
    assert s.periodic == (True, True, True) and s.box.tolist() == [[0, 3], [0, 3], [0, 3]]


def _lammps_frames(n=3):
    return list(iter_frames(SORTED))[:n]


def _as_xyz(path, snapshots, counts=None):
    """Snapshots written as extended XYZ, values in repr (float64 exactly); frame k keeps its first counts[k]
    particles."""
    frames = []
    for k, s in enumerate(snapshots):
        m = s.n_particles if counts is None else counts[k]
        (ox, hx), (oy, hy), (oz, hz) = s.box.tolist()
        comment = (f'Lattice="{hx - ox!r} 0 0 0 {hy - oy!r} 0 0 0 {hz - oz!r}" Origin="{ox!r} {oy!r} {oz!r}" '
                   f'pbc="T T T" Properties=id:I:1:type:I:1:pos:R:3:velo:R:3:radius:R:1 Time={float(s.time)!r} '
                   f"Timestep={s.timestep}")
        lines = [" ".join([str(i), str(t)] + [repr(float(v)) for v in (*p, *u, d / 2)])
                 for i, t, p, u, d in zip(s.ids[:m], s.attrs["types"][:m], s.positions[:m], s.velocities[:m],
                                          s.diameters[:m])]
        frames.append((comment, lines))
    return _write(path, frames)


def test_frames_with_a_changing_count_and_frame_selection(tmp_path):
    ref = _lammps_frames()
    path = _as_xyz(tmp_path / "run.xyz", ref, counts=[300, 250, 280])
    r = open_dump(path)
    assert [i.natoms for i in r.index()] == [300, 250, 280]
    got = list(iter_frames(path))
    for g, s, m in zip(got, ref, (300, 250, 280)):
        np.testing.assert_array_equal(g.positions, s.positions[:m])  # repr round-trips float64
        np.testing.assert_array_equal(g.velocities, s.velocities[:m])
        np.testing.assert_array_equal(g.diameters, s.diameters[:m])
        np.testing.assert_array_equal(g.ids, s.ids[:m])
        # box = origin + length: one rounding of the sum, which repr's edges need not undo
        np.testing.assert_allclose(g.box, s.box, rtol=0, atol=1e-18)
        assert g.time == s.time and g.timestep == s.timestep
    sel = list(iter_frames(path, frames="1:3"))
    assert [s.n_particles for s in sel] == [250, 280]
    assert [s.timestep for s in iter_frames(path, time_range=f"{ref[1].time}:{ref[1].time}")] == [ref[1].timestep]
    with open(path, "rb") as src, gzip.open(path + ".gz", "wb") as dst:
        dst.write(src.read())
    assert get_reader(path + ".gz").format == "xyz"
    for a, b in zip(iter_frames(path + ".gz"), got):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.time == b.time
    whole = open(path + ".gz", "rb").read()
    open(path + ".gz", "wb").write(whole[: len(whole) * 3 // 4])  # a gzip stream cut short (a killed job)
    with pytest.warns(UserWarning, match=r"frame 2 is cut short \(\d+ of 280 particle lines\) \(the compressed "
                                         r"stream ends early: file cut short\); ignoring"):
        assert len(list(iter_frames(path + ".gz"))) == 2


def test_species_codes_hold_over_frames(tmp_path):
    props = 'Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1 Lattice="9 0 0 0 9 0 0 0 9"'
    path = _write(tmp_path / "sp.xyz", [(props, ["A 1 1 1 0 0 0 0.5", "B 2 2 2 0 0 0 0.5"]),
                                        (props, ["C 3 3 3 0 0 0 0.5", "B 2 2 2 0 0 0 0.5", "A 1 1 1 0 0 0 0.5"])])
    a, b = list(iter_frames(path))
    assert a.attrs["types"].tolist() == [1, 2] and b.attrs["types"].tolist() == [3, 2, 1]
    assert b.attrs["species"] == {"A": 1, "B": 2, "C": 3}
    # read from frame 1 on (--frames, a worker process): frame 0's species are numbered first all the same
    (c,) = list(iter_frames(path, frames="1"))
    assert c.attrs["types"].tolist() == [3, 2, 1]


def test_sizes_per_species_name_do_not_depend_on_where_reading_starts(tmp_path):
    """Per-type sizes were given by the species' codes (1, 2, ... in order of first appearance), which depend
    on where a reader starts (--frames, a --workers task, another file of the run): Fe appearing in frame 1
    and Cu in frame 2 got each other's diameters when frame 2 was read alone. By name they cannot; a number
    beside named species is refused, as is a species present without a value."""
    props = 'Properties=species:S:1:pos:R:3:velo:R:3 Lattice="9 0 0 0 9 0 0 0 9" Origin="0 0 0"'
    path = _write(tmp_path / "pour.xyz", [(props, ["Si 1 1 1 0 0 0"]),
                                          (props, ["Si 1 1 1 0 0 0", "Fe 2 2 2 0 0 0"]),
                                          (props, ["Cu 3 3 3 0 0 0", "Si 1 1 1 0 0 0", "Fe 2 2 2 0 0 0"])])
    sizes = {"Si": 0.1, "Fe": 0.2, "Cu": 0.3}
    whole = list(iter_frames(path, type_diameter=sizes))
    (alone,) = list(iter_frames(path, type_diameter=sizes, frames="2:3"))
    assert whole[2].diameters.tolist() == alone.diameters.tolist() == [0.3, 0.1, 0.2]
    with pytest.raises(NeqdiagError, match=r"pour.xyz, frame 0, line 2: --type-diameter 1=\.\.\.: the file names "
                                           r"its species \(Si\), .*give them by name, e.g. --type-diameter Si=VALUE"):
        list(iter_frames(path, type_diameter={1: 0.1}))
    with pytest.raises(NeqdiagError, match=r"frame 2, line 9: no diameter given for the species Cu "
                                           r"\(--type-diameter given for: Si Fe\)"):
        list(iter_frames(path, type_diameter={"Si": 0.1, "Fe": 0.2}))
    numbered = _write(tmp_path / "num.xyz", [(props, ["1 1 1 1 0 0 0"])])  # integer species: types by number
    assert list(iter_frames(numbered, type_diameter={1: 0.1}))[0].diameters.tolist() == [0.1]
    with pytest.raises(NeqdiagError, match=r"diameter given for the species Si by name, but this file's particle "
                                           r"types are numbers"):
        list(iter_frames(numbered, type_diameter={"Si": 0.1}))


def test_particles_outside_a_closed_face(tmp_path):
    """As in a text dump: a centre less than a diameter outside a non-periodic face (between neighbour-list
    rebuilds) is moved onto it; one farther out is refused with its line."""
    head = 'Lattice="1 0 0 0 1 0 0 0 1" pbc="T T F" Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1'
    path = _write(tmp_path / "o.xyz", [(head, ["A 0.5 0.5 0.5 0 0 0 0.05", "A 1.5 0.5 1.02 0 0 0 0.05"])])
    (s,) = list(iter_frames(path))
    assert s.positions[1, 2] == 1.0 and s.positions[1, 0] == 1.5  # x is periodic: left as it is
    path = _write(tmp_path / "p.xyz", [(head, ["A 0.5 0.5 0.5 0 0 0 0.05", "A 0.5 0.5 3 0 0 0 0.05"])])
    with pytest.raises(NeqdiagError, match=r"p.xyz, frame 0, line 4: particle outside the non-periodic box: z = 3"):
        list(iter_frames(path))


def test_a_frame_without_particles_needs_a_box(tmp_path):
    props = 'Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1'
    path = _write(tmp_path / "e.xyz", [(f'Lattice="9 0 0 0 9 0 0 0 9" {props}', [])])
    (s,) = list(iter_frames(path))
    assert s.n_particles == 0 and s.box.tolist() == [[0, 9], [0, 9], [0, 9]]
    path = _write(tmp_path / "f.xyz", [(props, [])])
    with pytest.raises(NeqdiagError, match=r"f.xyz, frame 0, line 2: no particles and no box"):
        list(iter_frames(path))
    (s,) = list(iter_frames(path, box=[[0, 1], [0, 2], [0, 3]]))
    assert s.n_particles == 0 and s.box.tolist() == [[0, 1], [0, 2], [0, 3]]


def test_a_lower_triangular_lattice_is_a_sheared_box(tmp_path):
    """LAMMPS's restricted triclinic cell (a along x, b in the xy plane): the particles go into its
    orthogonal cell, as for a sheared dump; a rotated cell is refused."""
    props = 'Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1'
    path = _write(tmp_path / "tri.xyz", [(f'Lattice="2 0 0 1 2 0 0 0 2" {props}',
                                          ["A 2.5 1.5 1 0 0 0 0.1", "A 0.5 0.5 1 0 0 0 0.1"])])
    (s,) = list(iter_frames(path))
    np.testing.assert_array_equal(s.box, [[0, 2], [0, 2], [0, 2]])
    assert s.attrs["tilt"].tolist() == [1.0, 0.0, 0.0]
    np.testing.assert_array_equal(s.positions, [[0.5, 1.5, 1], [0.5, 0.5, 1]])  # 2.5 is x = 0.5 in the cell
    rotated = _write(tmp_path / "rot.xyz", [(f'Lattice="0 2 0 2 0 0 0 0 2" {props}', ["A 1 1 1 0 0 0 0.1"])])
    with pytest.raises(NeqdiagError, match=r"rot.xyz, frame 0, line 2: Lattice cell vector a = \(0, 2, 0\): the cell "
                                           r"is neither orthogonal nor LAMMPS's restricted triclinic one"):
        list(iter_frames(rotated))


GOOD = 'Lattice="9 0 0 0 9 0 0 0 9" Properties=id:I:1:pos:R:3:velo:R:3:radius:R:1'
LINE = "{} 1 2 3 0.1 0.2 0.3 0.5"


@pytest.mark.parametrize("text, message", [
    # the count line
    (f"3.0\n{GOOD}\n" + "".join(LINE.format(k) + "\n" for k in range(3)),
     r"bad.xyz, frame 0, line 1: expected the particle count of frame 0 \(one integer on its line\), found '3.0'"),
    # a frame holding more lines than its count: the next count line is a particle line
    (f"1\n{GOOD}\n" + LINE.format(1) + "\n" + LINE.format(2) + "\n",
     r"frame 1, line 4: expected the particle count of frame 1 .*found '2 1 2 3 0.1 0.2 0.3 0.5' \(frame 0 holds "
     r"more than the 1 particle lines its count says\?\)"),
    # a line with a field lost
    (f"2\n{GOOD}\n" + LINE.format(1) + "\n1 2 3 0.1 0.2 0.3 0.5\n",
     r"frame 0, line 4: expected 8 fields \(as Properties id:I:1:pos:R:3:velo:R:3:radius:R:1 gives\), found 7: "
     r"'1 2 3 0.1 0.2 0.3 0.5'"),
    (f"1\n{GOOD.replace('radius:R:1', 'radius:X:1')}\n" + LINE.format(1) + "\n",
     r"frame 0, line 2: the comment line does not parse as extended XYZ: the triple 'radius:X:1' is not "
     r"name:type:count"),
    (f"1\n{GOOD.replace(':radius:R:1', ':radius:R')}\n" + LINE.format(1) + "\n",
     r"line 2: the comment line does not parse as extended XYZ: 11 fields separated by ':', not name:type:count"),
    (f"1\n{GOOD.replace('velo:R:3', 'velo:R:2')}\n" + LINE.format(1) + "\n",
     r"line 2: .*the property velo:R:2: expected 3 column\(s\) of type R or I"),
    (f"1\n{GOOD.replace('9 0 0 0 9 0 0 0 9', '9 9 9')}\n" + LINE.format(1) + "\n",
     r"line 2: .*Lattice holds 3 numbers; expected 9"),
    ('1\nLattice="9 0 0 0 9 0 0 0 9 Properties=pos:R:3\n1 2 3\n',
     r"line 2: the comment line does not parse as extended XYZ: a quote that is not closed"),
    (f"1\n{GOOD} Time=soon\n" + LINE.format(1) + "\n", r"line 2: .*Time='soon': not a number"),
    (f"1\n{GOOD} Origin=\"0 nan 0\"\n" + LINE.format(1) + "\n", r"line 2: .*Origin='0 nan 0': a value that is not finite"),
    (f"2\n{GOOD}\n" + LINE.format(1) + "\n2 1 2 3 nan 0.2 0.3 0.5\n",
     r"frame 0, line 4: non-finite value nan in column 5 \(vx\)"),
    (f"2\n{GOOD}\n" + LINE.format(1) + "\n2 1 2 3 0.1 0.2 zero 0.5\n",
     r"frame 0, line 4: vz \(column 7\) holds 'zero', not a number"),
    (f"3\n{GOOD}\n" + LINE.format(4) + "\n" + LINE.format(5) + "\n" + LINE.format(4) + "\n",
     r"frame 0, line 5: duplicated particle id 4 \(also on line 3\)"),
    (f"2\n{GOOD}\n" + LINE.format(1) + "\n2.5 1 2 3 0.1 0.2 0.3 0.5\n",
     r"frame 0, line 4: id \(column 1\) must be an integer, found '2.5'"),
    (f"1\n{GOOD}\n1 1 2 3 0.1 0.2 0.3 -0.5\n", r"frame 0, line 3: radius must be positive, found -0.5"),
    (f"3\n{GOOD}\n" + LINE.format(1) + "\n",
     r"bad.xyz: frame 0 is cut short \(1 of 3 particle lines\): the file holds no complete frame"),
    ("3\n", r"bad.xyz: frame 0 is cut short \(0 of 3 particle lines\)"),
    ("\x00\x01\x02\x89PNG\n", r"bad.xyz, frame 0, line 1: .* found binary content: not a text XYZ file"),
    ("5\n" + "a" * (1 << 20) + "\n", r"bad.xyz, frame 0, line 2: the comment line is longer than 1 MiB"),
])
@pytest.mark.parametrize("fast", [True, False])
def test_damaged_files_are_one_line_errors(tmp_path, monkeypatch, text, message, fast):
    """Each damage named with the file, frame and line, what was expected and what was found; the numpy
    path (no C parser) says the same as the C one."""
    if not fast:
        monkeypatch.setattr("neqdiag.io.xyz.HAVE_FAST_PARSER", False)
    path = tmp_path / "bad.xyz"
    path.write_text(text)
    with pytest.raises(NeqdiagError, match=message):
        list(iter_frames(str(path)))


def test_the_numpy_path_reads_what_the_c_parser_reads(tmp_path, monkeypatch):
    path = _small(tmp_path)
    (fast,) = list(iter_frames(path))
    monkeypatch.setattr("neqdiag.io.xyz.HAVE_FAST_PARSER", False)
    (slow,) = list(iter_frames(path))
    for name in ("positions", "velocities", "diameters", "masses", "omegas", "ids", "box"):
        np.testing.assert_array_equal(getattr(slow, name), getattr(fast, name), err_msg=name)
    np.testing.assert_array_equal(slow.attrs["types"], fast.attrs["types"])


def test_a_cut_last_frame_is_left_out_with_a_warning(tmp_path):
    path = _as_xyz(tmp_path / "cut.xyz", _lammps_frames())
    text = open(path).read()
    open(path, "w").write(text[: len(text) - 200])
    with pytest.warns(UserWarning, match=r"cut.xyz: frame 2 is cut short \(29\d of 300 particle lines\); ignoring"):
        assert len(list(iter_frames(path))) == 2


def test_a_tail_of_nul_bytes_is_a_cut(tmp_path):
    """NUL bytes from a count line to the end (a crashed file system's unwritten blocks) cut the file there: the
    frames before are read with a warning (it was 'found binary content: not a text XYZ file', an error); NULs
    followed by anything else stay that error."""
    path = _as_xyz(tmp_path / "a.xyz", _lammps_frames())
    data = open(path, "rb").read()
    start2 = data.rindex(b"\n300\n") + 1  # frame 2's count line
    ref = list(iter_frames(path, frames="0:2"))
    comment2 = data.index(b"\n", start2) + 1
    for j, nuls in [(start2, 4096), (start2 + 2, 4096), (len(data), 4096), (comment2, 4096), (comment2 + 3, 2 << 20)]:
        # (the last: NULs from inside the comment line, over the 1 MiB a line is read at most: was 'the comment
        # line is longer than 1 MiB', an error)
        open(path, "wb").write(data[:j] + b"\0" * max(len(data) - j, nuls))
        with pytest.warns(UserWarning, match=r"a.xyz: the file ends in NUL bytes from line \d+ on; ignoring"):
            got = list(iter_frames(path))
        assert len(got) == (3 if j == len(data) else 2)
        for a, b in zip(got, ref):
            np.testing.assert_array_equal(a.positions, b.positions)
    open(path, "wb").write(data[:start2] + b"\0" * 100 + b"300\n")
    with pytest.raises(NeqdiagError, match="found binary content: not a text XYZ file"):
        list(iter_frames(path))


def test_the_end_of_the_file_inside_or_after_the_last_line(tmp_path):
    """A last line without its newline that reads is kept (with the warning that its last value may be cut);
    a last line cut inside (fewer fields) is a cut last frame."""
    path = _as_xyz(tmp_path / "e.xyz", _lammps_frames(2))
    text = open(path).read()
    open(path, "w").write(text.rstrip("\n"))
    with pytest.warns(UserWarning, match="has no line end"):
        assert len(list(iter_frames(path))) == 2
    open(path, "w").write(text.rstrip("\n").rsplit(" ", 3)[0])
    with pytest.warns(UserWarning, match=r"e.xyz: frame 1 is cut short \(its last particle line is incomplete\)"):
        assert len(list(iter_frames(path))) == 1


def test_other_formats_are_not_taken_for_xyz(tmp_path):
    """Detection by content is conservative: a count line, then lines of one width that fits."""
    from neqdiag.io.xyz import XyzReader

    csv = tmp_path / "t.csv"
    csv.write_text("3\nx,y,z\n1,2,3\n")
    mercury = tmp_path / "m.data"
    mercury.write_text("1 0.1 0 0 0 1 1 1\n0.5 0.5 0.5 0 0 0 0.1 0 0 0 0 0 0 0\n")
    numbers = tmp_path / "n.txt"
    numbers.write_text("2\n3\n4\n5\n")
    for p in (csv, mercury, numbers, SORTED):
        assert not XyzReader.guess_can_open(str(p)), p
    named = tmp_path / "frames.txt"  # an XYZ file by any name is found by its content
    named.write_text(f"1\n{GOOD}\n{LINE.format(1)}\n")
    assert get_reader(str(named)).format == "xyz"


def test_info_and_analyze_on_the_command_line(tmp_path, capsys):
    from neqdiag.cli import main

    path = _as_xyz(tmp_path / "run.xyz", _lammps_frames())
    assert main(["info", path]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{path}: xyz, 3 frame(s), 300 particles"
    assert "  timesteps 4000 to 8000" in out and any(ln.startswith("  columns: id:I:1:type:I:1") for ln in out)
    assert "  box [0, 0.01] x [0, 0.01] x [0, 0.005] m; periodic: xyz" in out
    plain = _write(tmp_path / "plain.xyz", [("Atoms. Timestep: 5", ["1 0 0 0", "1 1 1 1"])])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the bounding box
        assert main(["info", plain]) == 0
    assert "particle diameters: not in the file" in capsys.readouterr().out
    summary = tmp_path / "a.json"
    assert main(["analyze", path, "--cells", "3", "3", "1", "--restitution", "0.9", "--frames", "0:2",
                 "-o", str(tmp_path / "a.nc"), "--summary", str(summary), "--quiet"]) == 0
    assert json.loads(summary.read_text())["frames"] == 2


def _mutated(data, seed):
    """``data`` with a few random damages: bytes changed, cut, inserted (tokens the parsers treat
    specially), lines swapped, the end cut off."""
    import random

    r = random.Random(seed)
    tokens = [b"nan", b"inf", b"-1", b"1e308", b"x", b"\n", b" ", b"\x00", b'"', b"=", b"[", b":", b"\r",
              b"99999999999999999999", b'Lattice="1 2"', b"\t"]
    data = bytearray(data)
    for _ in range(r.randint(1, 4)):
        op = r.randint(0, 4)
        if op == 0 and data:
            data[r.randrange(len(data))] = r.randrange(256)
        elif op == 1 and data:
            i = r.randrange(len(data))
            del data[i:i + r.randint(1, 20)]
        elif op == 2:
            i = r.randrange(len(data) + 1)
            data[i:i] = r.choice(tokens)
        elif op == 3:
            lines = bytes(data).split(b"\n")
            i, j = r.randrange(len(lines)), r.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
            data = bytearray(b"\n".join(lines))
        else:
            data = data[: r.randrange(len(data) + 1)]
    return bytes(data)


def test_damaged_files_give_snapshots_or_one_line_errors(tmp_path):
    """Random damage to extended, plain and ASE-style files (local runs over 25000 found the crashers fixed
    here: a CR after '=', a wild coordinate in the bounding-box warning): every one reads, or stops with a
    NeqdiagError, or warns (a cut last frame, no box); never another exception."""
    ext = open(_small(tmp_path), "rb").read()
    plain = b"3\nAtoms. Timestep: 10\n1 0.001 0.002 0.003\n2 0.004 0.005 0.006\n1 0.007 0.008 0.009\n" * 2
    ase = (b'2\nLattice="0.01 0 0 0.002 0.01 0 0 0 0.01" Properties=species:S:1:pos:R:3:masses:R:1:momenta:R:3:'
           b'radius:R:1 pbc="T T T"\nCu 0.001 0.002 0.003 2.0 0.1 0.2 0.3 0.0005\n'
           b"Fe 0.011 0.002 0.003 1.0 0.1 0.2 0.3 0.0005\n") * 2
    path = tmp_path / "f.xyz"
    for seed in range(300):
        path.write_bytes(_mutated((ext, plain, ase)[seed % 3], seed))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                list(iter_frames(str(path), need_velocity=seed % 2 == 0, diameter=0.001))
        except NeqdiagError:
            pass


EXTXYZ = os.path.join(DATA, "lammps_extxyz")


def test_a_real_lammps_dump_extxyz_reads_as_its_text_dump_with_the_box_given(tmp_path):
    """LAMMPS 22Jul2025 ``dump extxyz`` (in.extxyz: a box from x = -0.005, z = 0.01) writes a Lattice but no
    Origin: nothing in the file says where the box starts, so taking it from 0 0 0 is said (the particles
    here happen to fit [0, 0.02] along the closed z; one farther out is refused with the same hint). With
    --box the frames are those of the run's ``dump custom`` twin, exactly (both print %g of the same
    doubles)."""
    path = os.path.join(EXTXYZ, "off.extxyz")
    with pytest.warns(UserWarning, match=r"off.extxyz: LAMMPS's dump extxyz writes no Origin: the box is taken "
                                         r"from 0 0 0 \(give --box XLO XHI YLO YHI ZLO ZHI where the run's box starts "
                                         r"elsewhere\)"):
        got = list(iter_frames(path, diameter=0.001))
    assert got[0].box.tolist() == [[0, 0.01], [0, 0.01], [0, 0.02]]
    lines = open(path).read().splitlines(keepends=True)
    lines[2] = "Si -0.0045 0 0.025 0 0 0 0 0 0\n"  # a particle above 0.02, where the true box holds it
    high = tmp_path / "high.extxyz"
    high.write_text("".join(lines))
    with pytest.warns(UserWarning, match="no Origin"), \
            pytest.raises(NeqdiagError, match=r"high.extxyz, frame 0, line 3: particle outside the non-periodic box: "
                                              r"z = 0.025 not in \[0, 0.02\].*; the Lattice has no Origin, so the box "
                                              r"was taken from 0 0 0 .*give the box with --box"):
        list(iter_frames(str(high), diameter=0.001))
    box = [(-0.005, 0.005), (0, 0.01), (0.01, 0.03)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # --box given: nothing to say
        got = list(iter_frames(path, diameter=0.001, box=box, dt=1e-6))  # in.extxyz: timestep 1e-6
    ref = list(iter_frames(os.path.join(EXTXYZ, "off.dump")))
    assert [g.timestep for g in got] == [r.timestep for r in ref] == [0, 200, 400]
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g.positions, r.positions)
        np.testing.assert_array_equal(g.velocities, r.velocities)
        np.testing.assert_array_equal(g.box, r.box)
        assert g.periodic == r.periodic == (True, True, False)
        assert g.time == pytest.approx(r.time, rel=2e-16)  # step x --dt, one rounding (Time= holds 6 decimals)
    with pytest.warns(UserWarning, match=r"--box has the edges \[0.01, 0.01, 0.03\], the file's Lattice "
                                         r"\[0.01, 0.01, 0.02\]: --box is used"):
        list(iter_frames(path, diameter=0.001, box=[(-0.005, 0.005), (0, 0.01), (0.01, 0.04)], frames="0:1"))


def test_times_printed_with_too_few_digits_are_said_and_dt_gives_them(tmp_path):
    """LAMMPS's dump extxyz prints Time with %f (6 decimals): a frame every 3 steps of 2e-7 s read as 0, 1e-6,
    1e-6, 2e-6, written so to the output without a word, even with --dt. Frames of different steps with one
    Time are said; --dt gives time = step x dt (a Time that disagrees beyond its last digit is said)."""
    head = 'Timestep={} Time={} pbc="T T T" Lattice="9 0 0 0 9 0 0 0 9" Properties=species:S:1:pos:R:3:vel:R:3'
    frames = [(head.format(3 * k, f"{3 * k * 2e-7:f}") + ' Origin="0 0 0"', ["Si 1 1 1 0 0 0"]) for k in range(4)]
    path = _write(tmp_path / "t.extxyz", frames)
    with pytest.warns(UserWarning, match=r"t.extxyz: frames 1 and 2 \(steps 3 and 6\) have one Time=1e-06: it is "
                                         r"printed with too few digits .*give --dt DT"):
        assert [s.time for s in iter_frames(path, diameter=0.1)] == [0.0, 1e-6, 1e-6, 2e-6]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # consistent within the printed digit: nothing to say
        assert [s.time for s in iter_frames(path, diameter=0.1, dt=2e-7)] == [3 * k * 2e-7 for k in range(4)]
    with pytest.warns(UserWarning, match=r"t.extxyz, frame 1: Time=1e-06 but Timestep x --dt = 3e-05 s: the times "
                                         r"are step x --dt"):
        assert [s.time for s in iter_frames(path, diameter=0.1, dt=1e-5)] == [3 * k * 1e-5 for k in range(4)]


def test_a_real_sheared_lammps_dump_extxyz_gets_the_tilt_rate_from_its_neighbour_frames():
    """in.sheared: LAMMPS's 'fix deform xy erate 30 remap v' in a box from (-0.003, 0.002, 0.001), dumped as
    extxyz (a sheared Lattice, no Origin) and as dump custom. The particles LAMMPS had not yet re-wrapped are
    shifted into the orthogonal cell by a lattice vector: their velocities change by the tilt rate (0.3 m/s
    here), which the XYZ reader did not apply (no rate: '--box is not used' besides), so 13-14 of 200
    velocities per frame were 0.3 m/s off. The rate now comes from a neighbouring frame's Lattice and time,
    and --box's lower corner is the Origin: the frames are the text dump's, within float64 rounding of the
    shift (a few 1e-16 roundings of velocities of order 1, and of the 0.3 m/s shift: 1e-14 m/s)."""
    box = [(-0.003, 0.007), (0.002, 0.012), (0.001, 0.011)]
    got = list(iter_frames(os.path.join(EXTXYZ, "sheared.extxyz"), diameter=0.001, box=box, dt=1e-6))
    ref = list(iter_frames(os.path.join(EXTXYZ, "sheared.dump")))
    assert [g.timestep for g in got] == [r.timestep for r in ref] == [0, 500, 1000, 1500]
    assert sum(g.attrs["remapped_particles"] for g in got) > 0  # the case at stake occurs in this run
    for g, r in zip(got, ref):  # dump extxyz writes the atoms in id order (no ids), dump custom as they are
        o = np.argsort(r.ids)
        np.testing.assert_allclose(g.positions, r.positions[o], rtol=0, atol=1e-17)
        np.testing.assert_allclose(g.velocities, r.velocities[o], rtol=0, atol=1e-14)
        # the Lattice's and the bounds' tilts, both printed to full precision: a few roundings (measured 6e-15)
        np.testing.assert_allclose(g.attrs["tilt_rate"], r.attrs["tilt_rate"], rtol=1e-14)
        np.testing.assert_allclose(g.box, r.box, rtol=0, atol=1e-17)
    # one frame alone (--frames, a worker's task) takes the rate from the index just the same
    (last,) = list(iter_frames(os.path.join(EXTXYZ, "sheared.extxyz"), diameter=0.001, box=box, dt=1e-6,
                               frames="3:4"))
    np.testing.assert_allclose(last.velocities, ref[3].velocities[np.argsort(ref[3].ids)], rtol=0, atol=1e-14)


def test_a_last_line_without_a_line_end_that_reads_is_said(tmp_path):
    """A file cut inside the last number of its last line (a radius 0.345 of 0.345678) still parses: it was read
    without a word. It is read with a warning naming the line (a writer that omits the final newline is
    read the same way, and said)."""
    head = 'Lattice="9 0 0 0 9 0 0 0 9" Origin="0 0 0" Properties=id:I:1:pos:R:3:velo:R:3:radius:R:1'
    path = tmp_path / "cut.xyz"
    path.write_text(f"2\n{head}\n1 1 2 3 0.1 0.2 0.3 0.5\n2 4 5 6 0.1 0.2 0.3 0.345")
    with pytest.warns(UserWarning, match=r"cut.xyz: frame 0's last particle line \(line 4\) has no line end: the "
                                         r"file may be cut inside its last value"):
        (s,) = list(iter_frames(str(path)))
    assert s.diameters[1] == 0.69


def test_a_neighbour_frame_at_zero_tilt_gives_the_tilt_rate(tmp_path):
    """A shear with flips passes through xy = 0, where the Lattice is diagonal: that neighbour gave no tilt,
    so the next frame's re-wrapped particles kept velocities off by the tilt rate (with a warning that
    blamed missing times). Zero tilt is a tilt: rate (0.5 - 0) / (1 - 0) = 0.5 per time unit."""
    props = 'pbc="T T T" Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1'
    frames = [(f'Time=0 Lattice="1 0 0 0 1 0 0 0 1" Origin="0 0 0" {props}', ["A 0.5 0.5 0.5 0 0 0 0.05"]),
              (f'Time=1 Lattice="1 0 0 0.5 1 0 0 0 1" Origin="0 0 0" {props}', ["A 0.1 0.9 0.5 0 0 0 0.05"])]
    path = _write(tmp_path / "flip.xyz", frames)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no 'without the velocity change'
        got = list(iter_frames(path))
    np.testing.assert_array_equal(got[1].attrs["tilt_rate"], [0.5, 0.0, 0.0])


def test_named_species_converted_to_h5md_keep_one_code_per_name(tmp_path):
    """Two XYZ files naming their species in other orders (Si, Fe / Fe, Si) converted to one H5MD file:
    each file's codes went in as they were (Si 1 in one half, 2 in the other) and the names were lost. One
    code per name over the files now, the names kept (``neqdiag_species_names``), and sizes by name read
    back where the file has no diameters."""
    import h5py

    from neqdiag.io.h5md import write_h5md

    props = 'Lattice="9 0 0 0 9 0 0 0 9" Origin="0 0 0" Properties=species:S:1:pos:R:3:velo:R:3'
    a = _write(tmp_path / "a.xyz", [(f"Timestep=0 {props}", ["Si 1 1 1 0 0 0", "Fe 2 2 2 0 0 0"])])
    b = _write(tmp_path / "b.xyz", [(f"Timestep=5 {props}", ["Fe 2 2 2 0 0 0", "Si 1 1 1 0 0 0"])])
    sizes = {"Si": 0.1, "Fe": 0.2}
    out = tmp_path / "ab.h5"
    write_h5md(str(out), iter_frames([a, b], type_diameter=sizes))
    with h5py.File(out, "r+") as f:
        sp = f["particles/all/species"]
        assert [n.decode() if isinstance(n, bytes) else n for n in sp.attrs["neqdiag_species_names"]] == ["Si", "Fe"]
        assert sp["value"][:].tolist() == [[1, 2], [2, 1]]
        del f["particles/all/diameter"]  # as a file from elsewhere with species but no sizes
    got = list(iter_frames(str(out), type_diameter=sizes))
    assert [g.diameters.tolist() for g in got] == [[0.1, 0.2], [0.2, 0.1]]
    with pytest.raises(NeqdiagError, match=r"no species Cu in particles/all/species \(it names: Si Fe\)"):
        list(iter_frames(str(out), type_diameter={"Cu": 0.1}))


def test_an_error_elsewhere_in_a_last_frame_without_a_line_end_is_the_file_s(tmp_path):
    """As for LAMMPS text dumps: only an error on the unterminated last line makes the frame a cut one."""
    head = 'Lattice="9 0 0 0 9 0 0 0 9" Origin="0 0 0" Properties=id:I:1:pos:R:3:velo:R:3:radius:R:1'
    path = tmp_path / "u.xyz"
    path.write_text(f"2\n{head}\n1 1 2 3 0.1 0.2 0.3 0.5\n2 4 5 6 0.1 0.2 0.3 0.5\n"
                    f"2\n{head}\n1 1 2 3 0.1 0.2 0.3 -0.5\n2 4 5 6 0.1 0.2 0.3 0.345")
    with pytest.raises(NeqdiagError, match=r"u.xyz, frame 1, line 7: radius must be positive, found -0.5"):
        list(iter_frames(str(path)))


def test_a_lattice_without_origin_from_other_writers_is_not_warned_about(tmp_path):
    """The missing-Origin warning is for LAMMPS's dump extxyz only (recognised by its header): ASE's and
    others' cells start at 0 0 0, and their files were warned about too."""
    props = 'Lattice="9 0 0 0 9 0 0 0 9" Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1 pbc="T T T"'
    path = _write(tmp_path / "ase.xyz", [(props, ["Si 1 2 3 0 0 0 0.5"])])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (s,) = list(iter_frames(path))
    assert s.box.tolist() == [[0, 9], [0, 9], [0, 9]]
    lammps = _write(tmp_path / "lmp.extxyz", [(f"Timestep=0 Time=0.000000 {props}", ["Si 1 2 3 0 0 0 0.5"])])
    with pytest.warns(UserWarning, match="LAMMPS's dump extxyz writes no Origin"):
        list(iter_frames(lammps))


def test_named_species_converted_to_a_text_dump_get_one_type_per_name(tmp_path):
    """convert a.xyz b.xyz -o ab.dump wrote each file's own codes (Si type 1 in one frame, 2 in the next):
    one type per name now, and what each type stands for is said."""
    from neqdiag.io.lammps import write_lammps_dump

    props = 'Lattice="9 0 0 0 9 0 0 0 9" Origin="0 0 0" Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1'
    a = _write(tmp_path / "a.xyz", [(f"Timestep=0 {props}", ["Si 1 1 1 0 0 0 0.1", "Fe 2 2 2 0 0 0 0.1"])])
    b = _write(tmp_path / "b.xyz", [(f"Timestep=5 {props}", ["Fe 2 2 2 0 0 0 0.1", "Si 1 1 1 0 0 0 0.1"])])
    out = str(tmp_path / "ab.dump")
    with pytest.warns(UserWarning, match=r"ab.dump: the species are written as types Si=1 Fe=2"):
        write_lammps_dump(out, iter_frames([a, b]))
    got = list(iter_frames(out))
    assert [g.attrs["types"].tolist() for g in got] == [[1, 2], [2, 1]]
