"""`neqdiag info`, `neqdiag convert` and the reading options of `neqdiag analyze`."""

import json
import os

import numpy as np
import pytest
import xarray as xr

from neqdiag.cli import main
from neqdiag.io import iter_frames

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
SORTED = os.path.join(DATA, "lammps", "dump.shear.sorted.lammps")
GZ = os.path.join(DATA, "lammps", "dump.shear.lammps.gz")
INSERT = os.path.join(DATA, "liggghts", "dump.insert.liggghts")


def test_info_prints_what_the_dump_holds(capsys):
    assert main(["info", GZ, INSERT]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{GZ}: lammps, 7 frame(s), 300 particles"
    assert "  timesteps 4000 to 16000" in out and "  time 0.004 to 0.016 s" in out
    assert "  columns: id type x y z vx vy vz radius mass" in out
    assert "  box [0, 0.01] x [0, 0.01] x [0, 0.005] m; periodic: xyz; boundary pp pp pp" in out
    assert "  triclinic tilt xy xz yz = 0.002 0 0 m (mapped to the orthogonal cell)" in out
    assert "  units: si (converted to SI)" in out
    assert "  velocity precision: vx %.6g, vy %.6g, vz %.6g" in out
    assert f"{INSERT}: lammps, 6 frame(s), 0 to 300 particles" in out
    assert "  box [0, 0.02] x [0, 0.01] x [0, 0.04] m; periodic: none; boundary ff ff ff" in out


def test_convert_to_h5md_then_analyze_gives_the_same_result(tmp_path, capsys):
    h5 = tmp_path / "particles.h5"
    assert main(["convert", SORTED, "-o", str(h5)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote 7 frame(s) to {h5}"
    args = ["--cells", "2", "5", "1", "--restitution", "0.9"]
    for src, name in ((SORTED, "a"), (str(h5), "b")):
        assert main(["analyze", src, *args, "-o", str(tmp_path / f"{name}.nc"),
                     "--summary", str(tmp_path / f"{name}.json")]) == 0
    a, b = xr.open_dataset(tmp_path / "a.nc"), xr.open_dataset(tmp_path / "b.nc")
    for v in ("count", "eps_s", "u_x", "theta", "I_s", "Kn_vel", "flags", "theta_floor"):
        np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)
    sa = json.loads((tmp_path / "a.json").read_text())
    sb = json.loads((tmp_path / "b.json").read_text())
    assert sa["criteria"] == sb["criteria"]
    assert main(["convert", SORTED, "-o", str(h5)]) == 2  # refuses to overwrite


def test_convert_back_to_text_dump(tmp_path):
    """Positions in 17 digits (float64 exactly), masses kept (a mass column), velocities in the format they
    were read with (%.6g: nothing lost, and the same precision floor for theta)."""
    out = tmp_path / "back.dump"
    assert main(["convert", GZ, "--frames", "0:3", "-o", str(out)]) == 0
    for a, b in zip(iter_frames(str(out)), iter_frames(GZ)):
        np.testing.assert_array_equal(a.positions, b.positions)  # 17 digits round-trip float64
        np.testing.assert_array_equal(a.velocities, b.velocities)
        np.testing.assert_array_equal(a.masses, b.masses)
        assert a.attrs["printed_precision"] == b.attrs["printed_precision"] == {c: "%.6g" for c in ("vx", "vy", "vz")}
        np.testing.assert_array_equal(a.attrs["velocity_quantum"], b.attrs["velocity_quantum"])


def test_analyze_reading_options(tmp_path):
    """--frames, --time-range, --format, --type-diameter, --columns end up in the reader."""
    nodiam = tmp_path / "nodiam.txt"  # unusual name: needs --format
    with open(INSERT) as src, open(nodiam, "w") as dst:
        for line in src:
            parts = line.split()
            if line.startswith("ITEM: ATOMS"):
                line = "ITEM: ATOMS id type x y z u v w\n"
            elif len(parts) == 10:
                line = " ".join(parts[:8]) + "\n"
            dst.write(line)
    out = tmp_path / "a.nc"
    rc = main(["analyze", str(nodiam), "--format", "lammps", "--type-diameter", "1=0.001", "--type-diameter",
               "2=0.0015", "--columns", "vx=u,vy=v,vz=w", "--frames", "1::2", "--cells", "4", "2", "8",
               "--restitution", "0.9", "-o", str(out), "--summary", str(tmp_path / "a.json")])
    assert rc == 0
    ds = xr.open_dataset(out)
    assert ds["timestep"].values.tolist() == [4000, 12000, 20000]
    ref = xr.open_dataset(_analyze_ref(tmp_path))
    np.testing.assert_array_equal(ds["eps_s"].values, ref["eps_s"].values[1::2])
    rc = main(["analyze", SORTED, "--time-range", "0.0119:0.0141", "--cells", "1", "5", "1", "--restitution",
               "0.9", "-o", str(tmp_path / "t.nc"), "--summary", str(tmp_path / "t.json")])
    assert rc == 0
    assert xr.open_dataset(tmp_path / "t.nc")["timestep"].values.tolist() == [12000, 14000]


def _analyze_ref(tmp_path):
    out = tmp_path / "ref.nc"
    assert main(["analyze", INSERT, "--cells", "4", "2", "8", "--restitution", "0.9", "-o", str(out),
                 "--summary", str(tmp_path / "ref.json")]) == 0
    return out


@pytest.mark.parametrize("args,message", [
    (["--frames", "a:b"], "--frames: expected START:STOP:STEP of integers, found 'a:b'"),
    (["--time-range", "5"], "--time-range: expected T0:T1 in seconds, found '5'"),
    (["--type-diameter", "1=abc"], "--type-diameter: expected TYPE=VALUE (an integer type or a species name), "
                                   "found '1=abc'"),
    (["--type-diameter", "=1"], "--type-diameter: expected TYPE=VALUE with a positive value, found '=1'"),
    (["--columns", "vx"], "--columns: expected NAME=COLUMN pairs separated by commas, found 'vx'"),
    (["--units", "lj"], "reduced 'lj' units have no SI meaning: give the length, mass and time scales of one "
                        "reduced unit (lj_scales / --lj-scales L M T)"),
    (["--box", "0", "1", "0", "1", "0", "1"], f"{SORTED}: option(s) box do not apply to lammps files"),
])
def test_bad_options_one_line(tmp_path, capsys, args, message):
    rc = main(["analyze", SORTED, *args, "--cells", "1", "1", "1", "--restitution", "0.9", "-o",
               str(tmp_path / "a.nc"), "--summary", str(tmp_path / "a.json")])
    assert rc == 2
    assert capsys.readouterr().err == f"neqdiag: error: {message}\n"


def test_info_merges_per_rank_pieces_and_names_bounding_box_files(capsys):
    """The per-rank pieces of one dump are described as the one dump analyze reads (the gathered file's
    frames and particles); LIGGGHTS bounding-box files, which a glob also matches, as files without
    particles, not an error."""
    pieces = os.path.join(DATA, "lammps", "pieces")
    assert main(["info", os.path.join(pieces, "dump.proc.*.lammps"), os.path.join(pieces, "dump.all.lammps")]) == 0
    out = capsys.readouterr().out.splitlines()
    heads = [line for line in out if not line.startswith("  ")]
    assert heads == [f"{os.path.join(pieces, 'dump.proc.{0,1,2}.lammps')}: pieces, 4 frame(s), 100 particles",
                     f"{os.path.join(pieces, 'dump.all.lammps')}: lammps, 4 frame(s), 100 particles"]
    post = os.path.join(DATA, "liggghts", "post")
    assert main(["info", os.path.join(post, "insert_4000.vtk"), os.path.join(post, "insert_boundingBox_4000.vtk")]) == 0
    got = capsys.readouterr()
    assert "bounding-box files hold no particles" in got.err
    out = got.out.splitlines()
    assert f"{os.path.join(post, 'insert_4000.vtk')}: vtk, 1 frame(s), 60 particles" in out
    assert (f"{os.path.join(post, 'insert_boundingBox_4000.vtk')}: vtk, no frame of particles (a LIGGGHTS "
            "bounding-box file: the box of its particle file)") in out


def test_info_on_h5md_of_a_changing_count_says_slots_not_particles(tmp_path, capsys):
    """H5MD's index counts slots (empty ones hold id -1): a hopper converted from 2500 down to 525 particles
    was described as '2500 particles'."""
    from neqdiag.io.h5md import write_h5md
    from neqdiag.snapshot import Snapshot

    rng = np.random.default_rng(0)

    def snap(n, step):
        return Snapshot(positions=rng.uniform(0, 0.01, (n, 3)), velocities=rng.normal(0, 0.1, (n, 3)),
                        diameters=1e-3, box=[[0, 0.01]] * 3, ids=np.arange(1, n + 1), timestep=step)

    path = tmp_path / "h.h5"
    write_h5md(path, [snap(10, 0), snap(8, 100), snap(6, 200)])
    assert [s.n_particles for s in iter_frames(str(path))] == [10, 8, 6]  # the premise: slots padded
    assert main(["info", str(path)]) == 0
    assert "3 frame(s), 10 particle slots per frame (10 particles in the first frame, 6 in the last)" in \
        capsys.readouterr().out


def test_convert_to_a_text_dump_keeps_fixed_decimals_and_says_what_it_cannot_keep(tmp_path, capsys):
    """Velocities printed '%.2f' were rewritten at 9 digits, so their precision floor (a unit of the 2nd
    decimal) shrank 1e7-fold in the converted dump; in the unit style they were read in, the format is kept.
    float32 velocities (MDAnalysis' H5MD) cannot be kept by a text dump: said, with the way that keeps them."""
    rng = np.random.default_rng(3)
    head = ("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n200\nITEM: BOX BOUNDS pp pp pp\n0 0.01\n0 0.01\n0 0.01\n"
            "ITEM: ATOMS id x y z vx vy vz radius\n")
    rows = "".join(f"{i + 1} {p[0]:.6g} {p[1]:.6g} {p[2]:.6g} {v[0]:.2f} {v[1]:.2f} {v[2]:.2f} 0.0002\n"
                   for i, (p, v) in enumerate(zip(rng.uniform(0, 0.01, (200, 3)), rng.normal(0, 0.03, (200, 3)))))
    src = tmp_path / "f.dump"
    src.write_text(head + rows)
    assert main(["convert", str(src), "-o", str(tmp_path / "c.dump")]) == 0
    a, b = next(iter_frames(str(src))), next(iter_frames(str(tmp_path / "c.dump")))
    assert b.attrs["printed_precision"] == {"vx": "%.2f", "vy": "%.2f", "vz": "%.2f"}
    np.testing.assert_array_equal(a.attrs["velocity_quantum"], b.attrs["velocity_quantum"])
    np.testing.assert_array_equal(a.velocities, b.velocities)
    h5 = os.path.join(os.path.dirname(__file__), "..", "data", "h5md", "shear.mdanalysis.h5md")
    capsys.readouterr()
    assert main(["convert", h5, "--diameter", "5e5", "-o", str(tmp_path / "m.dump")]) == 0
    assert "velocities' resolution (float32, or fixed decimals in another unit) is not kept in a text dump" \
        in capsys.readouterr().err


# ---- shrink-wrapped boxes through convert and info ------------------------------------------------------------
SHRINK = os.path.join(DATA, "lammps_yaml", "shrink.dump")  # real LAMMPS, boundary p p fs: the top follows the spheres


def _reversed_frames(src, dst):
    """The frames of ``src`` in reverse order, renumbered 0, 5000, ...: a box that shrinks (the real frames,
    their shrink-wrapped top coming down from frame to frame)."""
    text = open(src).read()
    frames = ["ITEM: TIMESTEP\n" + f for f in text.split("ITEM: TIMESTEP\n")[1:]]
    with open(dst, "w") as fh:
        for k, f in enumerate(reversed(frames)):
            lines = f.split("\n")
            lines[1] = str(5000 * k)
            fh.write("\n".join(lines))
    return str(dst)


def _analysed(tmp_path, src, name, *extra):
    out = tmp_path / f"{name}.nc"
    assert main(["analyze", src, "--cells", "3", "3", "5", "--restitution", "0.9", *extra, "-o", str(out),
                 "--summary", str(tmp_path / f"{name}.json"), "--quiet"]) == 0
    return xr.open_dataset(out), json.loads((tmp_path / f"{name}.json").read_text())


@pytest.mark.parametrize("shape", ["growing", "shrinking"])
def test_convert_keeps_a_shrink_wrapped_box(tmp_path, capsys, shape):
    """A shrink-wrapped dump ('pp pp fs') converted to H5MD or to a text dump was analysed on its first frame's
    box: the converted file said 'none' (H5MD) or 'ff' (text) for z, so the grid did not cover the later, taller
    boxes ('1 particle(s) lie outside the non-periodic z range'). Both keep the flags now, and give the dump's
    grid (the union of the frames' boxes) and numbers, for a box that grows and one that shrinks."""
    src = SHRINK if shape == "growing" else _reversed_frames(SHRINK, tmp_path / "shrinking.dump")
    tops = [s.box[2, 1] for s in iter_frames(src)]
    assert tops == (sorted(tops) if shape == "growing" else sorted(tops, reverse=True)) and tops[0] != tops[-1]
    ref, ref_summary = _analysed(tmp_path, src, "ref")
    np.testing.assert_allclose(ref.z.values[[0, -1]], np.array([0.1, 0.9]) * max(tops), rtol=1e-12)
    for ext in ("h5", "dump"):
        conv = str(tmp_path / f"conv.{ext}")
        assert main(["convert", src, "-o", conv]) == 0
        got, summary = _analysed(tmp_path, conv, ext)
        for c in ("x", "y", "z"):
            np.testing.assert_array_equal(got[c].values, ref[c].values, err_msg=f"{ext}: grid {c}")
        assert got.attrs["cell_size_m"].tolist() == ref.attrs["cell_size_m"].tolist()
        assert set(got.data_vars) == set(ref.data_vars)
        for v in ref.data_vars:
            np.testing.assert_array_equal(got[v].values, ref[v].values, err_msg=f"{ext}: {v}")
        assert summary["criteria"] == ref_summary["criteria"]
        assert [s.attrs["boundary"] for s in iter_frames(conv)] == ["pp pp fs"] * 4
    capsys.readouterr()


def test_converted_files_carry_the_boundary_flags(tmp_path):
    """The text dump writes the flags the frames were read with; H5MD keeps them in box/neqdiag_boundary
    (its own 'boundary' says only periodic or none). A neqdiag_boundary that disagrees with 'boundary' is
    not used, with a warning."""
    import h5py

    dump, h5 = tmp_path / "c.dump", tmp_path / "c.h5"
    assert main(["convert", SHRINK, "--frames", "0:2", "-o", str(dump)]) == 0
    assert [line for line in dump.read_text().splitlines() if line.startswith("ITEM: BOX")] == \
        ["ITEM: BOX BOUNDS pp pp fs"] * 2
    assert main(["convert", SHRINK, "--frames", "0:2", "-o", str(h5)]) == 0
    with h5py.File(h5, "r+") as f:
        box = f["particles/all/box"]
        assert box.attrs["boundary"].tolist() == [b"periodic", b"periodic", b"none"]
        assert box.attrs["neqdiag_boundary"].tolist() == [b"pp", b"pp", b"fs"]
        box.attrs["neqdiag_boundary"] = np.array([b"pp", b"pp", b"pp"])
    with pytest.warns(UserWarning, match=r"box attribute neqdiag_boundary is \['pp', 'pp', 'pp'\]; expected three "
                      r"LAMMPS boundary flags such as \['pp', 'pp', 'fm'\] \(pp exactly where the boundary attribute "
                      r"\['periodic', 'periodic', 'none'\] says 'periodic'\): not used"):
        assert ["boundary" in s.attrs for s in iter_frames(str(h5))] == [False, False]


def test_info_gives_the_extent_of_a_shrink_wrapped_axis_over_all_frames(tmp_path, capsys):
    """info showed the first frame's box only, while analyze's grid spans every frame's box on a shrink-wrapped
    axis (a chute with a few ejected spheres: 2.12 m shown, a 4.13 m grid): the box is labelled as the first
    frame's and the extent over all frames given, for the dump, its yaml twin and its H5MD conversion."""
    h5 = tmp_path / "s.h5"
    assert main(["convert", SHRINK, "-o", str(h5)]) == 0
    capsys.readouterr()
    for path in (SHRINK, SHRINK.replace(".dump", ".yaml"), str(h5)):
        assert main(["info", path]) == 0
        out = capsys.readouterr().out.splitlines()
        assert "  box [0, 0.01] x [0, 0.01] x [0, 0.0199538] m in the first frame; periodic: xy; boundary pp pp fs" \
            in out, path
        assert "  z shrink-wrapped: [0, 0.0372516] m over all 4 frame(s) (analyze's grid covers every frame's box)" \
            in out, path
    assert main(["info", INSERT]) == 0  # closed box: no such line, the box as before
    out = capsys.readouterr().out
    assert "shrink-wrapped" not in out and "  box [0, 0.02] x [0, 0.01] x [0, 0.04] m; periodic: none" in out


def test_info_takes_the_velocity_precision_from_the_first_frame_with_particles(tmp_path, capsys):
    """A run that inserts its particles (LIGGGHTS insertion, LAMMPS fix pour) or dumps with 'dump_modify
    thresh' has an empty first frame: info printed no velocity precision at all. Its particles are inserted
    with vx = vy = 0, printed '0': those columns show no format (they were said as '%.1g', a format of one
    significant digit, from the one digit of a 0)."""
    assert main(["info", INSERT]) == 0  # frame 0 of the LIGGGHTS insertion holds no particle
    assert "  velocity precision: vx not known (every value 0), vy not known (every value 0), vz %.6f (from frame " \
        "1, the first whose particles move)" in capsys.readouterr().out.splitlines()
    fixed = tmp_path / "fixed.dump"  # vx printed 0.000000 in every row: its own format, %.6f, is known
    fixed.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\n"
                     "ITEM: ATOMS id type x y z vx vy vz radius\n1 1 0.1 0.2 0.3 0.000000 -0.123456 0.500000 0.005\n"
                     "2 1 0.6 0.7 0.8 0.000000 0.654321 0.250000 0.005\n")
    assert main(["info", str(fixed)]) == 0
    assert "  velocity precision: vx %.6f, vy %.6f, vz %.6f" in capsys.readouterr().out.splitlines()
    empty = tmp_path / "empty.dump"
    empty.write_text("".join(f"ITEM: TIMESTEP\n{k}\nITEM: NUMBER OF ATOMS\n0\nITEM: BOX BOUNDS pp pp ff\n0 1\n0 1\n"
                             "0 1\nITEM: ATOMS id type x y z vx vy vz radius\n" for k in (0, 100)))
    assert main(["info", str(empty)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "  velocity precision: not known (no frame holds particles)" in out
    still = tmp_path / "still.dump"  # particles, none moving in any frame
    still.write_text(empty.read_text().replace("NUMBER OF ATOMS\n0", "NUMBER OF ATOMS\n1").replace(
        "radius\n", "radius\n1 1 0.5 0.5 0.5 0 0 0 0.01\n"))
    assert main(["info", str(still)]) == 0
    assert "  velocity precision: not known (no particle moves in the first 11 frames that hold particles: a " \
        "printed 0 tells no format)" in capsys.readouterr().out.splitlines()
    # a first frame at rest (all velocities printed 0: '%.1g' said nothing of the format): the next frame's
    rest = tmp_path / "rest.dump"
    rest.write_text("".join(f"ITEM: TIMESTEP\n{k}\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp ff\n0 1\n0 1\n"
                            "0 1\nITEM: ATOMS id type x y z vx vy vz radius\n"
                            f"1 1 0.2 0.2 0.2 {v} {v} {v} 0.01\n2 1 0.7 0.7 0.7 {w} {w} {w} 0.01\n"
                            for k, v, w in ((0, "0", "0"), (100, "0.123457", "0.0123457"))))  # %g, 6 digits
    assert main(["info", str(rest)]) == 0
    assert "  velocity precision: vx %.6g, vy %.6g, vz %.6g (from frame 1, the first whose particles move)" in \
        capsys.readouterr().out.splitlines()
    assert main(["info", SHRINK]) == 0  # a first frame with particles: as before
    assert "  velocity precision: vx %.6g, vy %.6g, vz %.6g" in capsys.readouterr().out.splitlines()
