import json
import os

import numpy as np
import pytest
import xarray as xr

import neqdiag as nd
from neqdiag.cli import main

BED = os.path.join(os.path.dirname(__file__), "..", "data", "bed", "dump.bed.liggghts")
CELLS = ["20", "1", "27"]  # 3 mm cells (3 d_p) in x and z, one cell over the 6 mm depth


@pytest.fixture(scope="module")
def bed_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bed")
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "-o", str(out / "bed.nc"),
               "--summary", str(out / "bed.json"), "--figures", str(out / "fig")])
    return rc, out


def test_cli_on_bundled_liggghts_dump(bed_run):
    """Exit 0; netCDF and JSON as specified; p in [0, 1]; counts add up to cells x frames."""
    rc, out = bed_run
    assert rc == 0
    ds = xr.open_dataset(out / "bed.nc")
    summary = json.loads((out / "bed.json").read_text())
    frames, cells = summary["frames"], summary["cells_per_frame"]
    assert frames == ds.sizes["frame"] == 8 and cells == 20 * 27
    for name in ("count", "eps_s", "n", "d_p", "u_x", "u_y", "u_z", "theta_x", "theta_y", "theta_z",
                 "theta", "I_s", "I_s_T", "I_s_vel", "I_s_e", "Kn_frac", "Kn_gran", "Kn_vel", "flags"):
        assert name in ds, name
        assert ds[name].dims == ("frame", "x", "y", "z")
    assert ds["theta"].attrs["units"] == "m2 s-2"
    assert "flag_meanings" in ds["flags"].attrs
    assert int(ds["count"].sum()) == 3000 * 8
    for name in ("I_s", "Kn_frac", "Kn_gran", "Kn_vel"):
        c = summary["criteria"][name]
        assert 0.0 <= c["p"] <= 1.0
        n = c["counts"]
        assert n["valid"] + n["between"] + n["capped"] + n["empty"] == frames * cells
        assert 0 <= n["undefined"] <= n["nonfinite"] <= n["capped"]
        assert len(c["pdf"]["edges"]) == len(c["pdf"]["density"]) + 1
        # p agrees with the netCDF values
        v = ds[name].values[ds["count"].values > 0]
        assert c["p"] == pytest.approx(np.count_nonzero(v <= 0.1) / v.size)
    assert all(os.path.getsize(f) > 0 for f in summary["figures"])


def test_cli_refuses_to_overwrite(bed_run, capsys):
    _, out = bed_run
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "-o", str(out / "bed.nc"),
               "--summary", str(out / "bed.json")])
    assert rc == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err


@pytest.mark.parametrize("args,needle", [
    (["analyze", "nope.dump", "--cells", "2", "2", "2", "--restitution", "0.9", "-o", "a.nc", "--summary", "a.json"],
     "nope.dump: no such file"),
    (["analyze", BED, "--cells", "2", "2", "--restitution", "0.9", "-o", "a.nc", "--summary", "a.json"],
     "--cells"),
    (["analyze", BED, "--cells", "2", "2", "2", "--restitution", "0.9", "--criteria", "I_q", "-o", "a.nc",
      "--summary", "a.json"], "unknown criterion"),
    (["analyze", BED, "--cells", "2", "2", "2", "--restitution", "0.9", "--threads", "-1", "-o", "a.nc",
      "--summary", "a.json"], "--threads must be at least 0 (the usable CPUs), got -1"),
    (["analyze", BED, "--cells", "2", "2", "2", "--restitution", "0.9", "-o", "a.nc", "--summary", "a.json"],
     "NEQDIAG_THREADS: expected a positive integer or 0 (the usable CPUs), found 'many'"),
    (["frobnicate"], "invalid choice"),
])
def test_cli_user_errors_exit_2_one_line(tmp_path, capsys, monkeypatch, args, needle):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("NEQDIAG_THREADS", "many" if "NEQDIAG_THREADS" in needle else "1")
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("neqdiag: error:") and needle in err and "\n" not in err
    assert not os.path.exists(tmp_path / "a.nc")  # no half-written output


def test_cli_criteria_subset(tmp_path):
    """--criteria Kn_frac computes only Kn_frac (no velocity-based criteria in the output)."""
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "--criteria", "Kn_frac",
               "-o", str(tmp_path / "k.nc"), "--summary", str(tmp_path / "k.json")])
    assert rc == 0
    ds = xr.open_dataset(tmp_path / "k.nc")
    assert "Kn_frac" in ds and "I_s" not in ds and "Kn_vel" not in ds
    assert list(json.loads((tmp_path / "k.json").read_text())["criteria"]) == ["Kn_frac"]


def test_synth_writes_dump_and_truth(tmp_path):
    """neqdiag synth writes a LAMMPS dump that neqdiag reads, plus the exact truth."""
    dump = tmp_path / "scene.dump"
    assert main(["synth", "theta_gradient", "--cells", "8", "4", "4", "--per-cell", "30", "-o", str(dump)]) == 0
    truth = xr.open_dataset(tmp_path / "scene.truth.nc")
    assert truth.sizes == {"x": 8, "y": 4, "z": 4}
    assert {"eps_s", "theta", "I_s", "I_s_T", "Kn_gran"} <= set(truth.data_vars)
    rc = main(["analyze", str(dump), "--cells", "8", "4", "4", "--restitution", "0.9",
               "-o", str(tmp_path / "s.nc"), "--summary", str(tmp_path / "s.json")])
    assert rc == 0
    ds = xr.open_dataset(tmp_path / "s.nc").isel(frame=0)
    np.testing.assert_allclose(ds["x"], truth["x"], rtol=1e-9)
    # same cells, same physics: sampled eps_s agrees with the exact one within Poisson noise (30 per cell)
    rel = (ds["eps_s"] / truth["eps_s"] - 1).values
    assert abs(rel.mean()) < 4 / np.sqrt(30 * rel.size) and rel.std() < 2 / np.sqrt(30)


def test_convert_to_an_unknown_format_names_every_output_it_writes(tmp_path, capsys):
    """The message named .h5/.h5md and .dump only, though .hdf5, .lammpstrj, .lammps and .liggghts are written."""
    dump = tmp_path / "u.dump"
    assert main(["synth", "uniform", "--cells", "3", "3", "3", "--per-cell", "5", "-o", str(dump)]) == 0
    capsys.readouterr()
    assert main(["convert", str(dump), "-o", str(tmp_path / "u.txt")]) == 2
    assert ("unknown output format; use .h5, .h5md or .hdf5 (H5MD), or .dump, .lammpstrj, .lammps or .liggghts"
            in capsys.readouterr().err)
    assert main(["convert", str(dump), "-o", str(tmp_path / "u.lammpstrj")]) == 0
    assert len(list(nd.io.iter_frames(str(tmp_path / "u.lammpstrj")))) == 1


def test_the_accuracy_report_names_the_seed_it_was_run_with(tmp_path, monkeypatch):
    """Its 'Generated by' command left out --seed: rerun as written, it gave other numbers."""
    import neqdiag.accuracy

    got = {}
    monkeypatch.setattr(neqdiag.accuracy, "accuracy", lambda out, **kw: got.update(kw) or {"rows": 0})
    assert main(["accuracy", "-o", str(tmp_path / "acc"), "--quick", "--seed", "3"]) == 0
    assert got["command"].endswith("--quick --seed 3") and got["seed"] == 3


def test_synth_frames_are_steps_without_a_time(tmp_path):
    """synth's frames are independent samples: steps 0, 1, 2 and no ITEM: TIME (it wrote 'TIME 0' in every
    frame, a time standing still, shown by info as 'time 0 to 0 s')."""
    dump = tmp_path / "u.dump"
    assert main(["synth", "uniform", "--cells", "3", "3", "3", "--per-cell", "5", "--frames", "3",
                 "-o", str(dump)]) == 0
    assert "ITEM: TIME\n" not in dump.read_text()
    snaps = list(nd.io.iter_frames(str(dump)))
    assert [s.timestep for s in snaps] == [0, 1, 2] and all(np.isnan(s.time) for s in snaps)


@pytest.mark.parametrize("name", ["x.h5", "x.vtp", "x.npz", "x.csv", "x.nc", "x.dump.gz"])
def test_synth_refuses_a_name_of_another_format(tmp_path, capsys, name):
    """It writes a LAMMPS text dump: under x.h5 it was one, which no reader would then take for H5MD."""
    rc = main(["synth", "uniform", "--cells", "3", "3", "3", "--per-cell", "5", "-o", str(tmp_path / name)])
    assert rc == 2 and "synth writes a LAMMPS text dump" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_synth_refuses_unphysical_parameters_and_writes_nothing(tmp_path, capsys):
    """A scene with e outside [0, 1] (which analyze refuses) is a clear error, exit 2, and no file."""
    dump = tmp_path / "scene.dump"
    rc = main(["synth", "uniform", "--cells", "3", "3", "3", "--per-cell", "10", "--restitution", "1.2",
               "-o", str(dump)])
    assert rc == 2 and "restitution must lie in [0, 1], got 1.2" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_cli_never_writes_an_input(tmp_path, capsys):
    """-o naming the input is refused even with --overwrite; the input is unchanged."""
    dump = tmp_path / "in.dump"
    dump.write_bytes(open(BED, "rb").read())
    before = dump.read_bytes()
    rc = main(["analyze", str(dump), "--cells", *CELLS, "--restitution", "0.9", "-o", str(dump),
               "--summary", str(tmp_path / "s.json"), "--overwrite"])
    assert rc == 2 and "is also an input file" in capsys.readouterr().err
    assert dump.read_bytes() == before and not (tmp_path / "s.json").exists()


def test_cli_eps_max_changes_dense_flags(tmp_path):
    """--eps-max moves the packing limit of eq. 3.7: fewer cells flagged eps_above_max at 0.74."""
    counts = []
    for emax in ("0.3", "0.74"):
        rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "--eps-max", emax, "--quiet",
                   "-o", str(tmp_path / f"{emax}.nc"), "--summary", str(tmp_path / f"{emax}.json")])
        assert rc == 0
        counts.append(json.loads((tmp_path / f"{emax}.json").read_text())["flags"]["eps_above_max"])
    assert counts[0] > counts[1]


def test_cli_method_options_reach_the_outputs(tmp_path):
    """--method gaussian --width: attrs and summary record the mapping; floors and p_ci are written."""
    out = tmp_path / "g"
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "--method", "gaussian",
               "--width", "0.002", "--unbiased-theta", "--bootstrap", "5", "-q",
               "-o", str(out) + ".nc", "--summary", str(out) + ".json"])
    assert rc == 0
    summary = json.loads(open(str(out) + ".json").read())
    assert summary["mapping"]["binning_method"] == "gaussian"
    assert summary["mapping"]["kernel_width_m"] == 0.002
    assert summary["mapping"]["theta_estimator"] == "unbiased"
    assert summary["confidence"]["replicates"] == 5
    assert 0 <= summary["noise_floor"]["flagged_fraction"] <= 1
    lo, hi = summary["criteria"]["I_s"]["p_ci"]
    assert lo <= hi
    ds = xr.open_dataset(str(out) + ".nc")
    assert ds.attrs["binning_method"] == "gaussian" and ds.attrs["kernel_width_m"] == 0.002
    assert "I_s_floor" in ds and "Kn_vel_floor" in ds
    assert np.all(ds["flags"].values[np.isfinite(ds["I_s"].values)
                                      & (ds["I_s"].values <= ds["I_s_floor"].values)] & nd.FLAGS["below_noise_floor"][0])


@pytest.mark.parametrize("flag", ["--read-ahead", "--no-read-ahead"])
def test_read_ahead_gives_the_same_file(bed_run, tmp_path, flag):
    """With and without read-ahead (the next frame parsed in a thread; off by default) the same numbers."""
    out = tmp_path / "plain.nc"
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "-o", str(out), "--quiet",
               "--summary", str(tmp_path / "plain.json"), flag])
    assert rc == 0
    with xr.open_dataset(out) as a, xr.open_dataset(bed_run[1] / "bed.nc") as b:
        xr.testing.assert_identical(a.drop_attrs(deep=False), b.drop_attrs(deep=False))


def test_a_full_disk_while_writing_gives_one_line_and_keeps_the_frames(tmp_path, monkeypatch, capsys):
    """netCDF/HDF5 report a failed write (ENOSPC) as RuntimeError('NetCDF: HDF error'): one line naming the
    file and frame, exit 2. The frames complete before stay in the .part (they were removed, the work lost,
    though a full disk is no fault of the input: a probe), and --resume finishes the run once there is room,
    as the uninterrupted run gives it. The JSON summary's failure (OSError from the file system) leaves no
    half-written summary."""
    import errno
    import json

    import netCDF4

    from neqdiag.cli import main
    from neqdiag.io.lammps import write_lammps_dump
    from neqdiag.synthetic import Hole

    dump = tmp_path / "d.dump"
    frames = [Hole((6, 6, 1), 20).sample(seed=k) for k in range(3)]
    for k, s in enumerate(frames):
        s.timestep = 100 * k  # distinct steps: a repeated one would add its warning line
    write_lammps_dump(dump, frames)
    argv = ["analyze", str(dump), "--cells", "6", "6", "1", "--restitution", "0.9", "-o", str(tmp_path / "o.nc"),
            "--summary", str(tmp_path / "o.json"), "--quiet"]
    put = netCDF4.Variable._put

    def failing_put(self, data, start, *a, **k):
        if start[0] == 1:  # the second frame
            raise RuntimeError("NetCDF: HDF error")
        return put(self, data, start, *a, **k)

    monkeypatch.setattr(netCDF4.Variable, "_put", failing_put)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "o.nc.part: cannot write frame 1: NetCDF: HDF error (is the disk full?); the 1 " \
        "frame(s) written before are kept there: the same command with --resume continues once there is room" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.dump", "o.nc.part"]
    monkeypatch.setattr(netCDF4.Variable, "_put", put)
    assert main(argv + ["--resume"]) == 0
    ref = ["-o", str(tmp_path / "ref.nc"), "--summary", str(tmp_path / "ref.json")]
    assert main(argv[:8] + ref + ["--quiet"]) == 0
    with xr.open_dataset(tmp_path / "o.nc") as a, xr.open_dataset(tmp_path / "ref.nc") as b:
        for name in ("eps_s", "theta", "I_s", "flags"):
            np.testing.assert_array_equal(a[name].values, b[name].values)
    for name in ("o.nc", "o.json", "ref.nc", "ref.json"):
        (tmp_path / name).unlink()
    capsys.readouterr()

    def no_space(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(json, "dump", no_space)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "o.json: cannot write it: No space left on device" in err[0], err
    assert not (tmp_path / "o.json").exists() and not list(tmp_path.glob(".o.json.*"))


def test_a_warning_reached_twice_prints_once(tmp_path, capsys):
    """The same warning from two places of one run (here the old-style box, met by the frame index and by
    the read) is one line on stderr."""
    p = tmp_path / "old.dump"
    p.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS\n0 1\n0 1\n0 1\n"
                 "ITEM: ATOMS id type x y z vx vy vz radius\n1 1 0.1 0.1 0.1 0 0 0 0.01\n2 1 0.5 0.5 0.5 1 0 0 0.01\n")
    assert main(["analyze", str(p), "--cells", "2", "1", "1", "--restitution", "0.9", "-o", str(tmp_path / "o.nc"),
                 "--summary", str(tmp_path / "o.json"), "-q"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [line for line in err if "without boundary flags" in line] == [
        f"neqdiag: warning: {p}: 'ITEM: BOX BOUNDS' without boundary flags (an old LAMMPS dump): the box is taken "
        "as non-periodic, 'ff ff ff'"]


def test_a_warning_of_every_frame_prints_once_and_says_how_often_it_came(tmp_path, capsys):
    """Mass weighting of a dump without masses warns for each frame (its text names the frame): the first
    is printed, the others held back and counted in one closing line; other warnings print as before."""
    rng = np.random.default_rng(1)
    snaps = [nd.Snapshot(rng.random((300, 3)) * 0.01, rng.normal(0, 0.1, (300, 3)), 4e-4, [[0, 0.01]] * 3,
                         (True, True, True), timestep=100 * k) for k in range(5)]
    from neqdiag.io.lammps import write_lammps_dump

    dump = tmp_path / "nomass.dump"
    write_lammps_dump(dump, snaps)
    rc = main(["analyze", str(dump), "--cells", "3", "3", "3", "--restitution", "0.9", "--weighting", "mass",
               "--quiet", "-o", str(tmp_path / "m.nc"), "--summary", str(tmp_path / "m.json")])
    err = capsys.readouterr().err.splitlines()
    assert rc == 0
    mass = [line for line in err if "mass weighting without particle masses" in line]
    assert len(mass) == 2 and "frame 0" in mass[0]
    assert "came 4 more time(s), for other frames or files" in mass[1]


def test_sizes_given_twice_or_over_a_size_column_are_said(tmp_path, capsys):
    """--diameter and --type-diameter together are refused (which one applied was silent: the per-type
    one); a size given for a file with a radius column is not used, and a warning says so."""
    out = ["-o", str(tmp_path / "d.nc"), "--summary", str(tmp_path / "d.json"), "--quiet"]
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "--diameter", "1e-3",
               "--type-diameter", "1=2e-3", *out])
    assert rc == 2 and "give --diameter (one size for every particle) or --type-diameter" in capsys.readouterr().err
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "--diameter", "1e-3", *out])
    err = capsys.readouterr().err
    assert rc == 0 and "an input's radius column gives its particle sizes: --diameter is not used for it" in err


def test_ctrl_c_is_one_line_and_exit_130(tmp_path, capsys, monkeypatch):
    """An interrupt (Ctrl-C) ends with one line saying how to continue, not a traceback; exit 130 as a
    shell gives a process killed by SIGINT."""
    import neqdiag.pipeline

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(neqdiag.pipeline, "analyze", interrupted)
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "-o", str(tmp_path / "i.nc"),
               "--summary", str(tmp_path / "i.json")])
    err = capsys.readouterr().err.strip().splitlines()
    # nothing written yet: said so (it spoke of the frames kept in OUT.nc.part, which did not exist)
    assert rc == 130 and err == ["neqdiag: interrupted (no frame was written yet)"], err


@pytest.mark.parametrize("outputs, message", [
    (["-o", "{d}/same.nc", "--summary", "{d}/same.nc"], "is also the output {d}/same.nc"),
    (["-o", "{d}/c.nc", "--summary", "{d}/c.nc.part"], "c.nc.part: is also the output {d}/c.nc"),
    (["-o", "{d}/adir", "--summary", "{d}/s.json"], "adir: is a directory"),
    (["-o", "{d}/o.nc", "--summary", "{d}/adir"], "adir: is a directory"),
    (["-o", "{d}/afile/o.nc", "--summary", "{d}/s.json"], "a part of that path is a file, not a folder"),
    (["-o", "{d}/o.nc", "--summary", "/proc/s.json"], "s.json: cannot write into /proc"),
    (["-o", "{d}/o.nc", "--summary", "{d}/s.json", "--figures", "{d}/afile"], "--figures names a folder"),
])
def test_outputs_that_cannot_be_written_are_refused_before_the_analysis(tmp_path, capsys, outputs, message):
    """Colliding, directory or unwritable output paths: exit 2 before any frame is analysed, and nothing
    written (the netCDF was overwritten by the JSON of the same name; a directory or /proc failed after
    the whole run, with a traceback or a stale OUT.nc.part)."""
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    before = sorted(p.name for p in tmp_path.iterdir())
    args = [a.format(d=tmp_path) for a in outputs]
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "--quiet", *args])
    assert rc == 2 and message.format(d=tmp_path) in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == before and list((tmp_path / "adir").iterdir()) == []


def test_accuracy_outputs_are_checked_before_the_sweep(tmp_path, capsys):
    """An unwritable folder or report: exit 2 at once (the report's failed after the whole sweep)."""
    (tmp_path / "afile").write_text("x")
    for args, message in ((["-o", "/proc/x"], "cannot write into /proc/x"),
                          (["-o", str(tmp_path / "acc"), "--report", "/proc/r.md"], "/proc/r.md: cannot write into"),
                          (["-o", str(tmp_path / "afile")], "-o names a folder, and this is a file")):
        assert main(["accuracy", "--quick", *args]) == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "acc").exists()


def _dump_file():
    return os.path.join(os.path.dirname(__file__), "data", "lammps", "dump.shear.sorted.lammps")


def test_python_dash_m_runs_the_command_line():
    """``python -m neqdiag`` is the ``neqdiag`` command (a virtual environment's script may not be on PATH)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "neqdiag", "info", _dump_file()], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "lammps, 7 frame(s), 300 particles" in done.stdout


def test_output_into_a_closed_pipe_stops_quietly():
    """``neqdiag info dumps* | head -1``: the reader of the output has gone; the command stops with the status
    of a tool killed by SIGPIPE (141) and no traceback (it printed a BrokenPipeError traceback)."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "neqdiag", "info", _dump_file()], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # before the child has started: its first write finds no reader
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err, err


@pytest.mark.parametrize("extra, message", [
    (["--bootstrap", "-5"], "--bootstrap must be 0 (no intervals) or a number of replicates, got -5"),
    (["--cap", "0"], "--threshold and --cap must satisfy 0 < threshold < cap < inf"),
    (["--cap", "0.01"], "--threshold and --cap must satisfy 0 < threshold < cap < inf"),
    (["--threshold", "-1"], "--threshold and --cap must satisfy 0 < threshold < cap < inf"),
    (["--dt", "-1e-5"], "--dt must be a time step > 0 [s], got -1e-05"),  # '-1e-5': a number, not an option
    (["--dt", "0"], "--dt must be a time step > 0 [s], got 0"),
    (["--diameter", "-1e-3"], "--diameter must be > 0 (in the input's length unit), got -0.001"),
    (["--method", "gaussian", "--width", "1"], "the Gaussian kernel width 1 m exceeds the grid ("),
])
def test_options_that_cannot_mean_anything_are_refused(tmp_path, capsys, extra, message):
    """They were tracebacks (--bootstrap -5), null PDF edges and numpy warnings with exit 0 (--cap 0),
    negative or zero times (--dt), argparse's 'expected one argument' for '-1e-3', or a kernel wider than
    the box that ran for minutes and grew past 7 GB; nothing is written."""
    out = tmp_path / "o.nc"
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "-o", str(out),
               "--summary", str(tmp_path / "o.json"), "-q", *extra])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("neqdiag: error: ") and message in err, err
    assert os.listdir(tmp_path) == []


def test_a_grid_beyond_any_memory_is_refused(tmp_path, capsys):
    rc = main(["analyze", BED, "--cells", "100000", "100000", "100000", "--restitution", "0.9", "-o",
               str(tmp_path / "o.nc"), "--summary", str(tmp_path / "o.json"), "-q"])
    assert rc == 2 and "more than 1e+09 cells" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_resume_without_a_part_file_does_not_replace_a_finished_run(tmp_path, capsys):
    """--resume with no OUT.nc.part starts afresh: it replaced a finished OUT.nc (and its JSON), made with
    other options, without --overwrite."""
    args = ["analyze", BED, "--frames", "0:2", "--restitution", "0.9", "-o", str(tmp_path / "o.nc"),
            "--summary", str(tmp_path / "o.json"), "-q"]
    assert main([*args, "--cells", *CELLS]) == 0
    before = (tmp_path / "o.nc").read_bytes()
    capsys.readouterr()
    assert main([*args, "--cells", "8", "1", "9", "--resume"]) == 2
    assert "o.nc: exists; pass --overwrite to replace it" in capsys.readouterr().err
    assert (tmp_path / "o.nc").read_bytes() == before


@pytest.mark.parametrize("figures", ["o.nc", "o.json"])
def test_figures_on_an_output_name_are_refused_before_anything_is_written(tmp_path, capsys, figures):
    """--figures o.json made a folder o.json, finished o.nc, then failed on the summary (exit 2, o.nc left);
    --figures o.nc made the folder first and then refused the run with a confusing 'exists'."""
    rc = main(["analyze", BED, "--frames", "0:1", "--cells", *CELLS, "--restitution", "0.9", "-o",
               str(tmp_path / "o.nc"), "--summary", str(tmp_path / "o.json"), "--figures",
               str(tmp_path / figures), "-q"])
    assert rc == 2 and "--figures names the output" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_frame_slices_from_the_end_and_info_without_selections(tmp_path, capsys):
    """'--frames -2:' was argparse's 'expected one argument' (only '-1' parsed); info took --frames and
    --time-range and ignored them (it describes whole files)."""
    out = tmp_path / "c.h5"
    assert main(["convert", BED, "--frames", "-2:", "-o", str(out)]) == 0
    assert main(["convert", BED, "--frames", "-7::3", "-o", str(tmp_path / "d.h5")]) == 0
    import h5py

    with h5py.File(out) as f, h5py.File(tmp_path / "d.h5") as g:
        assert f["particles/all/position/value"].shape[0] == 2 and g["particles/all/position/value"].shape[0] == 3
    capsys.readouterr()
    assert main(["info", BED, "--frames", "2:4"]) == 2
    assert "--frames: info describes whole files" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # nor does info's help offer them (it listed both)
        main(["info", "--help"])
    help_text = capsys.readouterr().out
    assert "--frames" not in help_text and "--time-range" not in help_text and "--dt" in help_text
    # a time range from a negative time (argparse took '-0.5:1.35' for an option)
    assert main(["convert", BED, "--dt", "2.5e-6", "--time-range", "-0.5:1.35", "-o", str(tmp_path / "t.h5")]) == 0
    with h5py.File(tmp_path / "t.h5") as f:
        assert f["particles/all/position/value"].shape[0] == 1  # the frame at 1.3 s


def _same_outputs(a_nc, b_nc):
    with xr.open_dataset(a_nc) as a, xr.open_dataset(b_nc) as b:
        assert a.sizes["frame"] == b.sizes["frame"]
        for name in a.data_vars:
            np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def test_sigterm_stops_like_ctrl_c_and_the_run_resumes(tmp_path):
    """SIGTERM (timeout, kill, a batch scheduler's end of job) ended the process at once: the netCDF file was
    never closed, and about one kill in 30 left a frame marked complete unreadable, so --resume failed with a
    traceback every time. Now it is raised in the main thread as Ctrl-C is: one line, exit 143 (128 + 15),
    the partial file closed, and --resume gives the uninterrupted run's file. The signal is sent by the
    process to itself when its fourth frame is written (a real signal through the real handler, at a
    moment chosen, not raced)."""
    import signal
    import subprocess
    import sys

    out = ["--cells", *CELLS, "--restitution", "0.9", "--quiet", "--dt", "2.5e-6", "--summary", str(tmp_path / "t.json")]
    script = tmp_path / "run.py"
    script.write_text(
        "import os, signal, sys\n"
        "import neqdiag.output as o\n"
        "write = o.NetCDFFrameWriter.write\n"
        "def kill_at_4(self, *a, **k):\n"
        "    write(self, *a, **k)\n"
        "    if self.n_done == 4:\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "o.NetCDFFrameWriter.write = kill_at_4\n"
        "from neqdiag.cli import _console\n"
        f"sys.argv = ['neqdiag', 'analyze', {BED!r}, '-o', {str(tmp_path / 't.nc')!r}, *{out!r}]\n"
        "_console()\n")
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    err = p.stderr.strip().splitlines()
    assert p.returncode == 128 + signal.SIGTERM, p.stderr
    assert err == [f"neqdiag: terminated (SIGTERM) (the frames written so far are kept in {tmp_path / 't.nc'}.part: "
                   "the same command with --resume continues from there)"], err
    assert not (tmp_path / "t.nc").exists() and (tmp_path / "t.nc.part").exists()
    with xr.open_dataset(tmp_path / "t.nc.part") as part:  # closed properly: every field of frame 3 reads
        assert part["frame_complete"].values[:4].tolist() == [1, 1, 1, 1]
        assert np.isfinite(part["eps_s"].isel(frame=3).values).all()
    assert main(["analyze", BED, "-o", str(tmp_path / "t.nc"), *out, "--resume"]) == 0
    assert main(["analyze", BED, "-o", str(tmp_path / "ref.nc"), *out[:-1], str(tmp_path / "ref.json")]) == 0
    _same_outputs(tmp_path / "t.nc", tmp_path / "ref.nc")


@pytest.mark.parametrize("gap", [0.005, 0.05])
def test_ctrl_c_twice_during_workers_is_one_line_not_a_hang(tmp_path, gap):
    """Ctrl-C pressed twice (SIGINT to the process group, ``gap`` seconds apart) while a --workers 2 run writes
    its frames: the second one broke the worker pool's shutdown half way, and the run hung (its exit waited
    for a worker that waited for its next task) or ended with tracebacks (a probe: 2 runs in 6 hung). Now
    workers ignore Ctrl-C (their parent stops them), a second stop signal while the run stops is let pass,
    and the run ends with one line, exit 130, its complete frames kept for --resume."""
    import subprocess
    import sys

    part = tmp_path / "w.nc.part"
    script = tmp_path / "run.py"
    script.write_text(
        "import os, subprocess, sys\n"
        "import neqdiag.output as o\n"
        "write = o.NetCDFFrameWriter.write\n"
        "def interrupt_at_3(self, *a, **k):\n"
        "    write(self, *a, **k)\n"
        "    if self.n_done == 3:  # two Ctrl-C, from another process as a terminal sends them\n"
        f"        subprocess.Popen(['sh', '-c', 'kill -INT -{{0}}; sleep {gap}; kill -INT -{{0}}'.format(os.getpgid(0))])\n"
        "o.NetCDFFrameWriter.write = interrupt_at_3\n"
        "from neqdiag.cli import _console\n"
        f"sys.argv = ['neqdiag', 'analyze', {BED!r}, '--cells', *{CELLS!r}, '--restitution', '0.9', '--workers', '2',"
        f" '--quiet', '-o', {str(tmp_path / 'w.nc')!r}, '--summary', {str(tmp_path / 'w.json')!r}]\n"
        "_console()\n")
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120,
                       start_new_session=True)
    assert p.returncode == 130, p.stderr
    assert p.stderr.strip().splitlines() == [f"neqdiag: interrupted (the frames written so far are kept in {part}: "
                                             "the same command with --resume continues from there)"], p.stderr
    with xr.open_dataset(part) as ds:
        assert ds["frame_complete"].values[:3].tolist() == [1, 1, 1]


def test_a_third_stop_signal_ends_the_process_at_once(monkeypatch, capfd):
    """While a run stops (its first Ctrl-C), a second stop signal is let pass; a third ends the process at once
    (a clean-up that hangs can still be left), saying what that may cost."""
    import signal

    from neqdiag import cli

    monkeypatch.setattr(cli, "_signals", [])
    exits = []
    monkeypatch.setattr(cli.os, "_exit", exits.append)
    with pytest.raises(KeyboardInterrupt):
        cli._on_stop_signal(signal.SIGINT, None)
    cli._on_stop_signal(signal.SIGINT, None)
    assert exits == []
    cli._on_stop_signal(signal.SIGTERM, None)
    assert exits == [128 + signal.SIGTERM] and "stopped at once (a third stop signal)" in capfd.readouterr().err
    monkeypatch.setattr(cli, "_signals", [])
    with pytest.raises(cli.Terminated):
        cli._on_stop_signal(signal.SIGHUP, None)


def test_an_unreadable_frame_of_a_part_file_is_one_line(tmp_path, capsys, monkeypatch):
    """A frame marked complete that HDF5 cannot read back (a run killed outright can leave its records
    damaged; such a file cannot be made on purpose, so the read is made to fail as it did there, with
    netCDF's RuntimeError): --resume gave a traceback (exit 1); now one line saying to rerun without it."""
    out = ["--cells", *CELLS, "--restitution", "0.9", "--quiet", "-o", str(tmp_path / "u.nc"),
           "--summary", str(tmp_path / "u.json")]

    def stop_after_3(self, *a, **k):
        write(self, *a, **k)
        if self.n_done == 3:
            raise KeyboardInterrupt

    import neqdiag.output as o

    write = o.NetCDFFrameWriter.write
    monkeypatch.setattr(o.NetCDFFrameWriter, "write", stop_after_3)
    assert main(["analyze", BED, *out]) == 130
    monkeypatch.undo()
    load = xr.Dataset.load

    def damaged(self, *a, **k):
        if int(self["timestep"]) == int(ts[2]):
            raise RuntimeError("NetCDF: HDF error")
        return load(self, *a, **k)

    with xr.open_dataset(tmp_path / "u.nc.part") as part:
        ts = part["timestep"].values
    monkeypatch.setattr(xr.Dataset, "load", damaged)
    capsys.readouterr()
    assert main(["analyze", BED, *out, "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "u.nc.part: cannot resume: frame 2, marked complete, cannot be read back (NetCDF: " \
                             "HDF error)" in err[0] and "rerun without --resume" in err[0]


def test_outputs_are_renamed_last_so_a_run_stopped_while_writing_its_summary_resumes(tmp_path, monkeypatch):
    """OUT.nc was renamed before the figures and the summary were written: a run stopped there (Ctrl-C, a
    full disk for the JSON) left an OUT.nc without its summary, which --resume refused (only --overwrite,
    every frame again). Now the .part is renamed last: such a run leaves it complete, and --resume ends
    with the files of an uninterrupted run."""
    import neqdiag.pipeline as pl

    out = ["--cells", *CELLS, "--restitution", "0.9", "--quiet", "--summary", str(tmp_path / "s.json")]

    def full_disk(*a, **k):
        raise nd.errors.NeqdiagError("s.json: cannot write it: No space left on device")

    monkeypatch.setattr(pl, "write_summary", full_disk)
    assert main(["analyze", BED, "-o", str(tmp_path / "s.nc"), *out]) == 2
    monkeypatch.undo()
    assert not (tmp_path / "s.nc").exists() and (tmp_path / "s.nc.part").exists()
    assert main(["analyze", BED, "-o", str(tmp_path / "s.nc"), *out, "--resume"]) == 0
    assert (tmp_path / "s.json").exists() and not (tmp_path / "s.nc.part").exists()
    assert main(["analyze", BED, "-o", str(tmp_path / "r.nc"), *out[:-1], str(tmp_path / "r.json")]) == 0
    _same_outputs(tmp_path / "s.nc", tmp_path / "r.nc")


def test_figures_are_not_replaced_without_overwrite_and_are_written_whole(tmp_path, capsys, monkeypatch):
    """--figures replaced an earlier run's PNGs without --overwrite, followed a symbolic link (one pointing at
    the input dump had the dump overwritten with a PNG), and a full disk gave PIL's traceback after OUT.nc
    was final. Now: refused without --overwrite; a link is replaced, not followed; a failed write is one
    line, leaves no half-written PNG and keeps the complete .part for --resume."""
    import errno
    import shutil

    import matplotlib.figure

    dump = tmp_path / "bed.dump"
    shutil.copy(BED, dump)
    fig = tmp_path / "fig"
    fig.mkdir()
    (fig / "maps.png").write_bytes(b"old")
    out = ["--cells", *CELLS, "--restitution", "0.9", "--quiet", "--dt", "2.5e-6", "-o", str(tmp_path / "f.nc"),
           "--summary", str(tmp_path / "f.json"), "--figures", str(fig)]
    capsys.readouterr()
    assert main(["analyze", str(dump), *out]) == 2
    assert "fig: holds figures of an earlier run (maps.png); pass --overwrite" in capsys.readouterr().err
    (fig / "maps.png").unlink()
    (fig / "pdfs.png").symlink_to(dump)  # a link of a figure's name to the input, made after the check
    monkeypatch.setattr("neqdiag.cli._check_figures", lambda folder, overwrite: None)
    before = dump.read_bytes()
    save = matplotlib.figure.Figure.savefig

    def disk_full_at_maps(self, fname, *a, **k):
        save(self, fname, *a, **k)
        if "maps.png" in os.path.basename(str(fname)):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", disk_full_at_maps)
    assert main(["analyze", str(dump), *out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "maps.png: cannot write it: No space left on device" in err[0]
    assert dump.read_bytes() == before  # the link was replaced by the figure, the input untouched
    assert not (fig / "pdfs.png").is_symlink() and (fig / "pdfs.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in fig.iterdir()) == ["pdfs.png"]  # no maps.png, no temporary file
    assert (tmp_path / "f.nc.part").exists() and not (tmp_path / "f.nc").exists()
    monkeypatch.undo()
    assert main(["analyze", str(dump), *out, "--resume"]) == 0
    assert {"pdfs.png", "maps.png"} <= {p.name for p in fig.iterdir()} and (tmp_path / "f.nc").exists()


def test_an_allocation_failure_without_a_message_says_so(tmp_path, capsys, monkeypatch):
    """A MemoryError with no text (under ``ulimit -v``) printed 'out of memory ()'."""
    import neqdiag.pipeline

    def no_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(neqdiag.pipeline, "analyze", no_memory)
    rc = main(["analyze", BED, "--cells", *CELLS, "--restitution", "0.9", "-o", str(tmp_path / "m.nc"),
               "--summary", str(tmp_path / "m.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == ["neqdiag: error: out of memory (an allocation failed); use fewer cells or smaller inputs"]


def test_a_run_with_its_stdout_closed_ends_well(tmp_path):
    """Started with stdout closed (``>&-``; Python's sys.stdout is then None): the last flush raised
    AttributeError, exit 1, though every output was written (a probe)."""
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "neqdiag", "analyze", BED, "--cells", *CELLS, "--restitution", "0.9",
                        "-q", "-o", str(tmp_path / "c.nc"), "--summary", str(tmp_path / "c.json")],
                       stdout=None, stderr=subprocess.PIPE, text=True, timeout=300, preexec_fn=lambda: os.close(1))
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert (tmp_path / "c.nc").exists() and (tmp_path / "c.json").exists()
