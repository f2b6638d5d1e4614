"""``ITEM: BOX BOUNDS abc origin`` (LAMMPS 2024+ general triclinic; OVITO's LAMMPS dump export).

Real writers only: OVITO 3.x's exports of the bundled LIGGGHTS and LAMMPS dumps (every box, even a
rectangular one, in the ``abc origin`` form; committed in tests/data/ovito/ with their script), and
LAMMPS itself writes one run twice, with and without ``dump_modify triclinic/general yes``. Reading the ``abc origin`` file must give the
snapshots of the file in the other form; a box rotated out of LAMMPS's restricted orientation is
refused with the reason.
"""

import gzip
import os

import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.scenes.engines import run_engine

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
INSERT = os.path.join(DATA, "liggghts", "dump.insert.liggghts")  # ff ff ff box, 0 to 300 particles
SHEAR = os.path.join(DATA, "lammps", "dump.shear.lammps")  # xy tilt growing and flipping, no ITEM: TIME
SHEAR_DT = 1e-6  # in.shear's time step: the tilt rate (remap v) needs times in both files

OVITO = os.path.join(DATA, "ovito")  # OVITO 3.17.2's exports of the two dumps above (make_ovito.py there)


def _ovito_export(name):
    """The committed OVITO export ``name`` (gzip), checked to be in the form under test."""
    path = os.path.join(OVITO, name)
    with gzip.open(path, "rt") as fh:
        assert "ITEM: BOX BOUNDS abc origin" in fh.read(400)  # really the form under test
    return path


def test_ovito_export_of_a_rectangular_box_reads_as_the_original(same_snapshots):
    """OVITO writes the LIGGGHTS dump's box [0, 0.02] x [0, 0.01] x [0, 0.04] as a = (0.02, 0, 0), ...: the
    same snapshots, bit for bit (OVITO prints the same %g digits), except the printed format of a
    velocity column that holds only exact zeros (LIGGGHTS prints '0', OVITO '0.0'; a zero tells nothing
    of the format, and its quantum is 0 either way)."""
    out = _ovito_export("dump.insert.ovito.gz")
    got, ref = list(iter_frames(str(out))), list(iter_frames(INSERT))
    assert [f.n_particles for f in got] == [0, 60, 120, 180, 240, 300]
    for g, r in zip(got, ref):
        for c, name in enumerate(("vx", "vy", "vz")):
            if "printed_precision" in r.attrs and not np.any(r.velocities[:, c]):
                g.attrs["printed_precision"][name] = r.attrs["printed_precision"][name]
    same_snapshots(got, ref)
    assert got[-1].attrs["boundary"] == "ff ff ff" and "tilt" not in got[-1].attrs  # orthogonal, no shear


def test_ovito_export_of_a_sheared_box_reads_as_the_original():
    """The Lees-Edwards dump (xy from 0.002 m through the flip to -0.002 m) exported by OVITO as
    b = (xy, ly, 0): the same particles in the same orthogonal cell, the same tilt and tilt rate.

    The restricted form gives the box through its bounding box, xhi = xhi_bound - xy, one rounding
    more than origin + a_x: the two boxes may differ by an ulp (1.7e-18 m at 0.01 m), and so may the
    positions mapped with them (x - k a, |k| <= 1 here) and the tilt rate (d(xy) / dt of two such
    boxes: 0.5 m/s +- 1e-15). 1e-16 m is 1e-14 of the box and 1e9 below the printed precision.
    """
    out = _ovito_export("dump.shear.ovito.gz")
    got, ref = list(iter_frames(str(out), dt=SHEAR_DT)), list(iter_frames(SHEAR, dt=SHEAR_DT))
    assert len(got) == len(ref) == 7
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g.ids, r.ids)
        np.testing.assert_allclose(g.box, r.box, rtol=0, atol=1e-16)
        np.testing.assert_allclose(g.positions, r.positions, rtol=0, atol=1e-16)
        np.testing.assert_array_equal(g.velocities, r.velocities)
        np.testing.assert_array_equal(g.diameters, r.diameters)
        np.testing.assert_allclose(g.attrs["tilt"], r.attrs["tilt"], rtol=0, atol=1e-16)
        np.testing.assert_allclose(g.attrs["tilt_rate"], r.attrs["tilt_rate"], rtol=0, atol=1e-14)
        assert g.attrs["remapped_particles"] == r.attrs["remapped_particles"]
    assert {round(float(g.attrs["tilt"][0]), 6) for g in got} >= {0.002, -0.002}  # both sides of the flip


# A LAMMPS run in a general triclinic box, dumped in both forms. The box has an origin off zero and all
# three tilts; ROTATED turns a and b by 90 degrees about z (still right-handed), out of the restricted
# orientation that LAMMPS itself uses inside.
BOXES = {
    "restricted": ("0.01 0.0 0.0", "0.002 0.008 0.0", "0.001 -0.0015 0.005"),
    "orthogonal": ("0.01 0.0 0.0", "0.0 0.008 0.0", "0.0 0.0 0.005"),
    "rotated": ("0.0 0.01 0.0", "-0.008 0.002 0.0", "0.001 -0.0015 0.005"),
}
SCRIPT = """units si
atom_style sphere
boundary p p p
read_data data.box
create_atoms 1 random 40 12345 NULL
set type 1 diameter 0.0005
set type 1 density 2500
velocity all create 1e14 4928 dist gaussian
pair_style zero 0.001
pair_coeff * *
fix 1 all nve/sphere
timestep 1e-6
dump r all custom 2 dump.restricted id type x y z vx vy vz radius
dump g all custom 2 dump.general id type x y z vx vy vz radius
dump_modify g triclinic/general yes
run 4
"""


@pytest.fixture(scope="module")
def lammps_run(tmp_path_factory):
    """run(box name) -> (general dump, restricted dump) of a 4-step LAMMPS run in that box (run once)."""
    done = {}

    def run(name):
        if name not in done:
            a, b, c = BOXES[name]
            d = tmp_path_factory.mktemp(name)
            (d / "data.box").write_text(f"general triclinic box\n\n0 atoms\n1 atom types\n\n{a} avec\n{b} bvec\n"
                                        f"{c} cvec\n-0.003 0.001 0.002 abc origin\n")
            (d / "in.box").write_text(SCRIPT)
            run_engine("lammps", str(d / "in.box"), str(d), timeout=120)
            done[name] = str(d / "dump.general"), str(d / "dump.restricted")
        return done[name]

    return run


@pytest.mark.parametrize("name", ["restricted", "orthogonal"])
def test_lammps_general_dump_of_a_restricted_box(lammps_run, name):
    """Same run, both forms: same snapshots. The box from the bounding box may differ from origin + a_x
    by an ulp (see the OVITO shear test), and so may positions mapped into the orthogonal cell: 1e-16 m,
    1e-14 of the box, 1e8 below the 6-digit positions printed. Velocities are as printed in both (the
    tilts do not change: no remap v correction)."""
    general, restricted = lammps_run(name)
    with open(general) as fh:
        assert "ITEM: BOX BOUNDS abc origin pp pp pp" in fh.read()
    got, ref = list(iter_frames(general, dt=1e-6)), list(iter_frames(restricted, dt=1e-6))
    assert len(got) == len(ref) == 3
    for g, r in zip(got, ref):
        np.testing.assert_allclose(g.box, r.box, rtol=0, atol=1e-16)
        assert g.box[:, 0].tolist() == [-0.003, 0.001, 0.002]  # the origin, exactly as printed
        np.testing.assert_array_equal(g.ids, r.ids)
        np.testing.assert_allclose(g.positions, r.positions, rtol=0, atol=1e-16)
        np.testing.assert_array_equal(g.velocities, r.velocities)
        assert g.attrs.get("remapped_particles") == r.attrs.get("remapped_particles")
        if name == "restricted":
            np.testing.assert_array_equal(g.attrs["tilt"], [0.002, 0.001, -0.0015])
            np.testing.assert_array_equal(g.attrs["tilt"], r.attrs["tilt"])
        else:
            assert "tilt" not in g.attrs and "tilt" not in r.attrs


def test_lammps_general_dump_of_a_rotated_box_is_refused(lammps_run):
    general, restricted = lammps_run("rotated")
    with pytest.raises(NeqdiagError) as info:
        list(iter_frames(general))
    msg = str(info.value)
    assert msg.startswith(f"{general}, frame 0, line 6: general triclinic box ('BOX BOUNDS abc origin') not in "
                          "LAMMPS's restricted orientation (a along +x, b in the xy plane with b_y > 0, c_z > 0): "
                          "found a = (")
    assert msg.endswith("neqdiag bins in axis-aligned cells and does not rotate particles: write the dump without "
                        "'dump_modify triclinic/general yes' (LAMMPS then writes the restricted box, 'BOX BOUNDS "
                        "xy xz yz', and coordinates in it), or rotate the system into that orientation before "
                        "exporting it")
    assert "\n" not in msg
    assert len(list(iter_frames(restricted, dt=1e-6))) == 3  # what the message advises reads


def _edit_box(path, out, row, values):
    """The dump at ``path`` with line ``row`` (0-based) of every frame's abc box replaced by ``values``."""
    lines = open(path).read().split("\n")
    for i, ln in enumerate(lines):
        if ln.startswith("ITEM: BOX BOUNDS abc origin"):
            lines[i + 1 + row] = values
    out.write_text("\n".join(lines))
    return str(out)


def test_rounding_residue_off_the_axes_is_accepted_a_real_rotation_is_not(lammps_run, tmp_path):
    """LAMMPS itself leaves a_x = 2.2e-18 (of |a| = 0.01) in the rotated box: such residues of a rotation
    round trip are taken as zero (1e-12 of the longest edge at most). A tilt of b out of the xy plane by
    1e-6 rad is a rotation, and is refused naming the b line (line 7 of frame 0)."""
    general, _ = lammps_run("restricted")
    residue = _edit_box(general, tmp_path / "residue.dump", 0, "1.0e-02 2.2e-18 -2.2e-18 -3.0e-03")
    for g, r in zip(iter_frames(residue, dt=1e-6), iter_frames(general, dt=1e-6)):
        np.testing.assert_array_equal(g.positions, r.positions)
        np.testing.assert_array_equal(g.box, r.box)
    tilted = _edit_box(general, tmp_path / "tilted.dump", 1, "2.0e-03 8.0e-03 8.0e-09 1.0e-03")
    with pytest.raises(NeqdiagError, match=r"^.*tilted\.dump, frame 0, line 7: general triclinic box .* found "
                                           r"b = \(0\.002, 0\.008, 8e-09\); "):
        list(iter_frames(tilted))
    left = _edit_box(general, tmp_path / "left.dump", 2, "1.0e-03 -1.5e-03 -5.0e-03 2.0e-03")
    with pytest.raises(NeqdiagError, match=r"frame 0, line 8: .* found c = \(0\.001, -0\.0015, -0\.005\); "):
        list(iter_frames(left))
