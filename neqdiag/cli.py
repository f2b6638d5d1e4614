"""Command-line interface: ``neqdiag analyze``, ``convert``, ``info``, ``synth``, ``scene``, ``accuracy``.

A thin layer: each handler parses arguments and calls one public function.
User errors (:class:`neqdiag.NeqdiagError`, bad options) print one line
``neqdiag: error: ...`` and return 2, without a traceback.
"""

import argparse
import errno
import math
import os
import re
import sys
import tempfile
import time
import warnings

from . import __version__
from ._atomic import check_replaceable
from .closures import G0_CLOSURES
from .errors import NeqdiagError, OutputError, WorkerDied
from .snapshot import MAX_LENGTH
from .stats import CAP, THRESHOLD
from .units import UNIT_STYLES

__all__ = ["main"]

# The bootstrap re-bins every frame once per replicate (B replicates cost about B times the
# analysis), so it is opt-in, like everything a scene may not need.
_BOOT = 0


# argparse takes '-1e-3' for an option (its own pattern knows '-1' and '-.5' only): numbers with exponents
# too, frame slices from the end ('--frames -2:', '-12::3') and time ranges ('--time-range -0.5:0.005')
_NEGATIVE_NUMBER = re.compile(r"^-\.?\d")  # no option of neqdiag starts with '-' and a digit


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):
        raise NeqdiagError(message)


def _add_analyze(sub):
    from .binning import METHODS, WEIGHTINGS

    p = sub.add_parser("analyze", help="bin dumps and evaluate I_s and the Knudsen numbers",
                       description="Bin particle dumps to cells, evaluate the continuum-validity "
                                   "criteria of Zhao & Wang and write netCDF + JSON.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="dump files or globs")
    p.add_argument("--cells", nargs=3, type=int, required=True, metavar=("NX", "NY", "NZ"))
    p.add_argument("--restitution", type=float, required=True, metavar="E",
                   help="normal coefficient of restitution")
    _add_reader_options(p)
    p.add_argument("--criteria", default="I_s,Kn_frac,Kn_gran,Kn_vel",
                   help="comma-separated subset of I_s,I_s_T,I_s_vel,I_s_e,Kn_frac,Kn_gran,Kn_vel")
    p.add_argument("--threshold", type=float, default=THRESHOLD)
    p.add_argument("--cap", type=float, default=CAP)
    p.add_argument("--closure", default=None, choices=sorted(G0_CLOSURES),
                   help="g0 closure (default gidaspow_1994, seed eq. 3.7)")
    p.add_argument("--eps-max", type=float, default=None,
                   help="maximum packing of the default closure (seed: 0.63)")
    p.add_argument("--bounds", nargs=6, type=float, default=None,
                   metavar=("XLO", "XHI", "YLO", "YHI", "ZLO", "ZHI"),
                   help="grid bounds in metres (default: the first frame's box; on a periodic axis they must "
                        "be the box's)")
    p.add_argument("--method", default="centre", choices=sorted(METHODS),
                   help="particle-to-cell mapping: centre (seed, default), volume (overlap), gaussian (kernel)")
    p.add_argument("--width", type=float, default=None, metavar="W",
                   help="Gaussian kernel width in metres (--method gaussian; default half the smallest cell)")
    p.add_argument("--weighting", default="number", choices=WEIGHTINGS,
                   help="average velocities and theta over particles (seed) or weighted by mass")
    p.add_argument("--unbiased-theta", action="store_true",
                   help="apply the N/(N-1) bias correction to theta (seed: off)")
    p.add_argument("--floor-positions", default="poisson", choices=("poisson", "hard_sphere"),
                   help="count statistics of the Kn_frac noise floor: Poisson (default, errs high on dense "
                        "real packings) or the hard-sphere S(0) of Carnahan-Starling (large-cell limit)")
    p.add_argument("--bootstrap", type=int, default=_BOOT, metavar="B",
                   help=f"bootstrap replicates for the confidence intervals of p and the PDFs "
                        f"(default {_BOOT}; 0 skips them)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    p.add_argument("--structures", default=None, choices=["bubbles"],
                   help="classify cells (bubble interior/edge, emulsion, freeboard, empty), find bubbles "
                        "and split the statistics by class (off by default)")
    p.add_argument("--bubble-threshold", type=float, default=None, metavar="EPS_G",
                   help="gas fraction above which a cell belongs to a bubble (default 0.8)")
    p.add_argument("--height-axis", default=None, choices=["x", "y", "z"],
                   help="axis opposite gravity, for --structures (default z)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.nc")
    p.add_argument("--summary", required=True, metavar="OUT.json")
    p.add_argument("--figures", default=None, metavar="DIR")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    p.add_argument("--compress", action="store_true",
                   help="zlib-compress the netCDF variables (about 1.4x smaller, several times slower to write)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run from OUT.nc.part, skipping the frames it holds")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display or result line")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="processes analysing frames/files, this one included: N - 1 workers beside it "
                        "(default 1: serial)")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="threads parsing each large frame of a text dump (default 1, or NEQDIAG_THREADS; "
                        "0: the usable CPUs, at most 4; with --workers/--scheduler: per worker)")
    p.add_argument("--read-ahead", action=argparse.BooleanOptionalAction, default=False,
                   help="serial runs: read and bin the next frame in a thread while this one's cells are analysed "
                        "(measured on two cores: 1.49-1.67x faster on 50 frames of 100k particles, 0.84-1.24x on two "
                        "frames of 1M particles; ~10 %% more peak memory; default: off)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the frames on a dask.distributed scheduler (e.g. tcp://host:8786)")
    p.set_defaults(func=_run_analyze)


def _check_outputs(outputs, inputs, overwrite):
    """Refuse, before any analysis, outputs that would replace an input file or each other (with the
    partial file of a netCDF output among them), an existing file without --overwrite, a directory, and a
    folder that cannot be made or written to."""
    real_inputs = {os.path.realpath(p) for p in inputs}
    taken = {}
    for path in outputs:
        real = os.path.realpath(path)
        for own in (real, real + ".part") if path.endswith(".nc") else (real,):
            if own in taken:
                raise NeqdiagError(f"{path}: is also the output {taken[own]}; give each output its own name")
            taken[own] = path
    for path in outputs:
        if os.path.realpath(path) in real_inputs:
            raise NeqdiagError(f"{path}: is also an input file; inputs are never written to")
        if os.path.isdir(path):
            raise NeqdiagError(f"{path}: is a directory; give a file name")
        check_replaceable(path)
        if path.endswith(".nc"):
            check_replaceable(path + ".part")  # the netCDF file is written there first
        if os.path.exists(path) and not overwrite:
            raise NeqdiagError(f"{path}: exists; pass --overwrite to replace it")
        _check_writable_folder(path)


def _check_writable_folder(path):
    """The folder of ``path`` exists or can be made, and a file can be created there."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        why = ("a part of that path is a file, not a folder" if exc.errno in (errno.EEXIST, errno.ENOTDIR)
               else exc.strerror or str(exc))
        raise NeqdiagError(f"{path}: cannot write into {folder} ({why})") from None


def _check_numbers(args):
    """Options whose values cannot mean anything, refused before any input is read."""
    if args.workers < 1:
        raise NeqdiagError(f"--workers must be at least 1, got {args.workers}")
    if args.workers != 1 and args.scheduler is not None:  # (it was ignored without a word)
        raise NeqdiagError(f"--workers {args.workers} with --scheduler: the dask cluster's workers run the frames; "
                           "give one of the two")
    if args.threads is not None and args.threads < 0:
        raise NeqdiagError(f"--threads must be at least 0 (the usable CPUs), got {args.threads}")
    if args.bootstrap < 0:
        raise NeqdiagError(f"--bootstrap must be 0 (no intervals) or a number of replicates, got {args.bootstrap}")
    if not (0 < args.threshold < args.cap) or not math.isfinite(args.cap):
        raise NeqdiagError(f"--threshold and --cap must satisfy 0 < threshold < cap < inf (the seed: 0.1 and 10), "
                           f"got {args.threshold:g} and {args.cap:g}")
    if args.dt is not None and not (args.dt > 0 and math.isfinite(args.dt)):
        raise NeqdiagError(f"--dt must be a time step > 0 [s], got {args.dt:g}")
    if args.diameter is not None and not (args.diameter > 0 and math.isfinite(args.diameter)):
        raise NeqdiagError(f"--diameter must be > 0 (in the input's length unit), got {args.diameter:g}")
    if args.width is not None and not (args.width > 0 and math.isfinite(args.width)):
        raise NeqdiagError(f"--width must be a kernel width > 0 [m], got {args.width:g}")
    for flag in ("box", "bounds"):
        v = getattr(args, flag, None)
        if v is not None and not all(math.isfinite(x) and abs(x) <= MAX_LENGTH for x in v) or v is not None and \
                not all(hi > lo for lo, hi in zip(v[0::2], v[1::2])):
            limit = f"{MAX_LENGTH:.0e}".replace("e+", "e")  # the Snapshot's bound, written 1e100
            raise NeqdiagError(f"--{flag} must give finite XLO < XHI, YLO < YHI, ZLO < ZHI (within {limit} m; the "
                               f"input's length unit), got {' '.join(f'{x:g}' for x in v)}")


def _closure_kwargs(args):
    if args.eps_max is None:
        return None
    if not 0 < args.eps_max <= 1:
        raise NeqdiagError(f"--eps-max must lie in (0, 1], got {args.eps_max}")
    if args.closure not in (None, "gidaspow_1994"):
        raise NeqdiagError("--eps-max applies to the default closure gidaspow_1994 only")
    return {"eps_max": args.eps_max}


def _run_analyze(args):
    import xarray as xr

    from .output import NetCDFFrameWriter
    from .pipeline import analyze, expand_inputs, write_summary
    from .progress import Progress

    inputs = expand_inputs(args.inputs)
    _check_numbers(args)
    # a resume without OUT.nc.part starts afresh: a finished OUT.nc is replaced only with --overwrite
    resumable = args.resume and os.path.exists(args.output + ".part")
    _check_outputs([args.output, args.summary], inputs, args.overwrite or resumable)
    if args.read_ahead:  # the reader thread's malloc arena would keep its own free top (neqdiag._alloc)
        from ._alloc import default_trim

        default_trim()
    if args.figures:
        for own in (args.output, args.output + ".part", args.summary):
            if os.path.realpath(args.figures) == os.path.realpath(own):
                raise NeqdiagError(f"{args.figures}: --figures names the output {own}; give the figures their "
                                   "own folder")
        if os.path.exists(args.figures) and not os.path.isdir(args.figures):
            raise NeqdiagError(f"{args.figures}: --figures names a folder, and this is a file")
        _check_writable_folder(os.path.join(args.figures, "figure.png"))
        _check_figures(args.figures, args.overwrite or resumable)
    t0 = time.perf_counter()
    writer = NetCDFFrameWriter(args.output, overwrite=args.overwrite or args.resume, resume=args.resume,
                               compress=args.compress)
    progress = Progress(enabled=False if args.quiet else None)
    ok, failed = False, False
    try:
        _, summary = analyze(inputs, cells=tuple(args.cells), restitution=args.restitution,
                             units=args.units, criteria=args.criteria, threshold=args.threshold,
                             cap=args.cap, closure=args.closure, diameter=args.diameter,
                             closure_kwargs=_closure_kwargs(args),
                             bounds=args.bounds, writer=writer, progress=progress,
                             workers=args.workers, scheduler=args.scheduler, threads=args.threads,
                             format=args.format,
                             frames=args.frames, time_range=args.time_range,
                             reader_options=_reader_options(args), **_structure_options(args),
                             method=args.method, width=args.width, weighting=args.weighting,
                             unbiased=args.unbiased_theta, floor_positions=args.floor_positions,
                             bootstrap=args.bootstrap, seed=args.seed, read_ahead=args.read_ahead)
        ok = True
    except (NeqdiagError, MemoryError) as exc:
        # bad input or options (a grid too large): leave no partial output, except a resumed run's earlier
        # frames; a worker that died (not the input's fault) leaves them for --resume, as an interrupt does
        failed = not args.resume and not isinstance(exc, (WorkerDied, OutputError))
        if isinstance(exc, WorkerDied):  # its message holds the placeholder OUT.nc.part: the real name, or none
            raise WorkerDied(_named_part(str(exc), writer)) from None
        raise
    finally:
        progress.close()
        # renamed to OUT.nc only once the figures and the summary are written (below): stopped before,
        # the run leaves OUT.nc.part, which --resume finishes, not an OUT.nc without its summary
        writer.close(success=ok, discard=failed, rename=False)
    summary["wall_time_s"] = time.perf_counter() - t0
    if args.figures:
        from .plots import save_figures

        with xr.open_dataset(writer.part) as ds:
            summary["figures"] = save_figures(ds, summary, args.figures)
    write_summary(summary, args.summary, overwrite=True)
    writer.commit()
    if not args.quiet:
        line = ", ".join(f"{k}: p = {v['p']:.3f}" if v["p"] is not None else f"{k}: no solids"
                         for k, v in summary["criteria"].items())
        print(f"{summary['frames']} frame(s) x {summary['cells_per_frame']} cells; {line}")
        if "structures" in summary:
            first = next(iter(summary["criteria"]))
            by = summary["criteria"][first]["by_class"]
            per = ", ".join(f"{k} {v['p']:.3f}" for k, v in by.items() if v["p"] is not None)
            print(f"{summary['structures']['bubbles']['count']} bubble(s); {first} p by class: {per}")
    return 0


def _check_figures(folder, overwrite):
    """Refuse to replace a previous run's figures without --overwrite (as for OUT.nc and the summary)."""
    from .plots import FIGURE_NAMES

    found = [n for n in FIGURE_NAMES if os.path.lexists(os.path.join(folder, n))]
    if found and not overwrite:
        raise NeqdiagError(f"{folder}: holds figures of an earlier run ({', '.join(found)}); pass --overwrite to "
                           "replace them, or give another --figures folder")


def _add_reader_options(p, select=True):
    """Options that say how to read the inputs (shared by analyze, convert, info; ``select=False``: the
    frame selection is not offered, for info, which describes whole files, and is not in its help)."""
    g = p.add_argument_group("reading the input")
    g.add_argument("--format", default=None,
                   help="input format: lammps, lammps-binary, lammps-yaml, h5md, vtp, pvd, vtk, mercury, xyz, table, npz "
                   "(default: from the content, then the name)")
    g.add_argument("--units", default=None, choices=sorted(UNIT_STYLES) + ["lj"],
                   help="LAMMPS unit style of the input (default si; ITEM: UNITS in a dump overrides it, with a "
                        "warning where it differs from --units given)")
    g.add_argument("--lj-scales", nargs=3, type=float, default=None, metavar=("L", "M", "T"),
                   help="SI length [m], mass [kg] and time [s] of one reduced unit, for --units lj")
    # kept out of info's help, but still parsed there, so that `info --frames` says why it is refused
    g.add_argument("--frames", default=None, metavar="START:STOP:STEP",
                   help="frames to read, over all inputs together (e.g. 10:200:5, -1 for the last)" if select
                   else argparse.SUPPRESS)
    g.add_argument("--time-range", default=None, metavar="T0:T1",
                   help="frames with T0 <= time <= T1 [s]" if select else argparse.SUPPRESS)
    g.add_argument("--dt", type=float, default=None, metavar="DT",
                   help="time step [s], for the times of dumps without ITEM: TIME (time = step x DT)")
    g.add_argument("--columns", default=None, metavar="NAME=COLUMN,...",
                   help="map custom column names, e.g. vx=c_vel[1],vy=c_vel[2],vz=c_vel[3]")
    g.add_argument("--diameter", type=float, default=None,
                   help="particle diameter for inputs without radius/diameter (input length unit)")
    g.add_argument("--type-diameter", action="append", default=None, metavar="TYPE=D",
                   help="diameter of particle type TYPE (input length unit); repeat per type")
    g.add_argument("--type-density", action="append", default=None, metavar="TYPE=RHO",
                   help="material density of particle type TYPE (input units), for masses; repeat per type")
    g.add_argument("--box", nargs=6, type=float, default=None, metavar=("XLO", "XHI", "YLO", "YHI", "ZLO", "ZHI"),
                   help="simulation box [m] for inputs without one (VTK, tables, XYZ without Lattice, H5MD without box "
                   "edges)")
    g.add_argument("--group", default=None, metavar="NAME",
                   help="H5MD particle group under /particles (default 'all', or the only one)")
    g.add_argument("--periodic", default=None, metavar="AXES",
                   help="periodic axes (e.g. xy) for inputs without boundary information (VTK, tables, XYZ without "
                   "pbc)")


def _per_type(items, what):
    if not items:
        return None
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        # an integer type (LAMMPS, tables, H5MD species), or a species name (XYZ files: 'Fe=0.001')
        key = int(key) if re.fullmatch(r"[+-]?\d+", key) else key
        try:
            out[key] = float(value)
        except ValueError:
            raise NeqdiagError(f"--{what}: expected TYPE=VALUE (an integer type or a species name), found "
                               f"{item!r}") from None
        if not sep or key == "" or not out[key] > 0:
            raise NeqdiagError(f"--{what}: expected TYPE=VALUE with a positive value, found {item!r}")
    return out


def _reader_options(args):
    """Reader keyword arguments from the parsed options (None where not given)."""
    from .io.columns import parse_mapping

    periodic = None
    if args.periodic is not None:
        bad = set(args.periodic) - set("xyz")
        if bad:
            raise NeqdiagError(f"--periodic: expected some of x, y, z, found {args.periodic!r}")
        periodic = tuple(a in args.periodic for a in "xyz")
    if getattr(args, "diameter", None) is not None and args.type_diameter:
        raise NeqdiagError("give --diameter (one size for every particle) or --type-diameter (per type), "
                           "not both")
    return {
        "lj_scales": args.lj_scales,
        "dt": args.dt,
        "columns": parse_mapping(args.columns) or None,
        "type_diameter": _per_type(args.type_diameter, "type-diameter"),
        "type_density": _per_type(args.type_density, "type-density"),
        "box": None if args.box is None else [args.box[0:2], args.box[2:4], args.box[4:6]],
        "periodic": periodic,
        "group": args.group,
    }


def _io_options(args):
    """All reading options for iter_frames / describe."""
    opts = {"units": args.units or "si", "diameter": args.diameter, **_reader_options(args)}
    return {k: v for k, v in opts.items() if v is not None}


def _add_convert(sub):
    p = sub.add_parser("convert", help="convert dumps to H5MD (or a LAMMPS text dump)",
                       description="Read any supported input and write it as an H5MD file (.h5, .h5md), "
                                   "with diameters, box, boundary and units, or as a LAMMPS text dump "
                                   "(.dump, .lammpstrj; SI, 17 digits).")
    p.add_argument("inputs", nargs="+", metavar="INPUT")
    p.add_argument("-o", "--output", required=True, metavar="OUT.h5")
    p.add_argument("--overwrite", action="store_true")
    _add_reader_options(p)
    p.set_defaults(func=_run_convert)


def _run_convert(args):
    from .io import iter_frames
    from .pipeline import expand_inputs

    inputs = expand_inputs(args.inputs)
    _check_outputs([args.output], inputs, args.overwrite)
    frames = iter_frames(inputs, format=args.format, frames=args.frames,
                         time_range=args.time_range, **_io_options(args))
    out = args.output.lower()
    if out.endswith((".h5", ".h5md", ".hdf5")):
        from .io.h5md import write_h5md

        n = write_h5md(args.output, frames, overwrite=True)
    elif out.endswith((".dump", ".lammpstrj", ".lammps", ".liggghts")):
        from .io.lammps import write_lammps_dump

        n = write_lammps_dump(args.output, frames, precision=17)
    else:
        raise NeqdiagError(f"{args.output}: unknown output format; use .h5, .h5md or .hdf5 (H5MD), or .dump, "
                          ".lammpstrj, .lammps or .liggghts (a LAMMPS text dump)")
    print(f"wrote {n} frame(s) to {args.output}")
    return 0


def _add_info(sub):
    p = sub.add_parser("info", help="say what dumps hold, without analysing them",
                       description="Print the format, frames, particle counts, columns, box, boundary, "
                                   "units and printed precision of each input.")
    p.add_argument("inputs", nargs="+", metavar="INPUT")
    _add_reader_options(p, select=False)
    p.set_defaults(func=_run_info)


def _run_info(args):
    from .io import check_options, open_dump, order_by_timestep
    from .io.info import describe, format_info
    from .pipeline import expand_inputs

    opts = _io_options(args)
    for name in ("frames", "time_range"):
        if getattr(args, name, None) is not None:
            raise NeqdiagError(f"--{name.replace('_', '-')}: info describes whole files (their frames, steps and "
                               "times); the option selects frames for analyze and convert")
    paths = expand_inputs(args.inputs)
    # the per-rank pieces of one dump merged into one input, as analyze reads them; in the order given
    check_options(paths, args.format, opts)
    with warnings.catch_warnings():  # info prints the inputs in the order given: no word on their order
        warnings.filterwarnings("ignore", message=r".* inputs have no timestep")
        readers = order_by_timestep([open_dump(p, format=args.format, strict=len(paths) == 1,
                                               **{"need_velocity": False, **opts}) for p in paths])
    where = {p: k for k, p in enumerate(paths)}
    for r in sorted(readers, key=lambda r: where.get(getattr(r.path, "pieces", (r.path,))[0], 0)):
        print(format_info(describe(r.path, format=args.format, strict=len(paths) == 1, **opts)))
    return 0


def _structure_options(args):
    """Keywords of ``analyze`` for --structures; its sub-options alone are a usage error."""
    if args.structures is None:
        for opt, val in (("--bubble-threshold", args.bubble_threshold), ("--height-axis", args.height_axis)):
            if val is not None:
                raise NeqdiagError(f"{opt} needs --structures bubbles")
        return {}
    return {"structures": args.structures, "bubble_threshold": args.bubble_threshold,
            "height_axis": args.height_axis}


def _add_synth(sub):
    from .synthetic import SCENES

    p = sub.add_parser("synth", help="write a synthetic scene as a LAMMPS dump plus its exact truth",
                       description="Sample a synthetic scene and write it as a LAMMPS text dump "
                                   "(SI) with SCENE.truth.nc holding the exact fields and criteria.")
    p.add_argument("scene", choices=sorted(SCENES))
    p.add_argument("--cells", nargs=3, type=int, required=True, metavar=("NX", "NY", "NZ"))
    p.add_argument("--per-cell", type=float, required=True, metavar="N")
    p.add_argument("--frames", type=int, default=1, help="independent samples, one per frame")
    p.add_argument("--seed", type=int, default=0,
                   help="frame k is drawn with seed SEED + k: space the seeds of separate dumps by --frames or "
                        "more, or they share frames")
    p.add_argument("--eps-s", type=float, default=0.2)
    p.add_argument("--theta", type=float, default=1e-2, help="reference granular temperature [m^2/s^2]")
    p.add_argument("--diameter", type=float, default=1e-3, help="particle diameter [m]")
    p.add_argument("--restitution", type=float, default=0.9)
    p.add_argument("-o", "--output", required=True, metavar="SCENE.dump")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_run_synth)


def _run_synth(args):
    from .io import READERS
    from .synthetic import write_scene

    name = args.output.lower()
    other = next((r.format for r in READERS.values() if r.format != "lammps"
                  and any(name.endswith(ext) for ext in r.extensions)), None)
    if other is not None or name.endswith((".nc", ".json", ".gz", ".bz2", ".xz", ".zst")):
        raise NeqdiagError(f"{args.output}: synth writes a LAMMPS text dump; give it a name such as "
                           f"scene.dump (this one says {other or 'another format'})")
    truth = write_scene(args.scene, args.output, cells=tuple(args.cells), per_cell=args.per_cell,
                        frames=args.frames, seed=args.seed, overwrite=args.overwrite,
                        eps_s=args.eps_s, theta=args.theta, d_p=args.diameter,
                        restitution=args.restitution)
    print(f"wrote {args.output} and {truth}")
    return 0


def _add_scene(sub):
    from .scenes.engines import ENGINES
    from .scenes.presets import PRESETS

    p = sub.add_parser("scene", help="run a DEM scene with known physics (LIGGGHTS or LAMMPS)",
                       description="Write the input script of a scene, run it on a real DEM engine and "
                                   "leave the dump, the script and scene.json in DIR. hcs: homogeneous "
                                   "cooling; shear: Lees-Edwards simple shear (LAMMPS); bed: vibrated bed; "
                                   "collision: two-particle and wall impacts (restitution check).")
    p.add_argument("scene", choices=("hcs", "shear", "bed", "collision"))
    p.add_argument("-o", "--output", required=True, metavar="DIR")
    p.add_argument("--engine", choices=ENGINES, default=None,
                   help="DEM engine (default: the first installed, LIGGGHTS first; shear: LAMMPS)")
    p.add_argument("--preset", choices=sorted(PRESETS), default="geldart_d",
                   help="particles of seed 002 Table 2 (default geldart_d: 1.2 mm, 1500 kg/m^3, e = 0.9)")
    p.add_argument("--particles", type=int, default=None, metavar="N", help="number of particles")
    p.add_argument("--eps-s", type=float, default=None, help="solid fraction (hcs, shear)")
    p.add_argument("--restitution", type=float, default=None, help="override the preset's e_n")
    p.add_argument("--friction", type=float, default=None,
                   help="sliding friction mu (default 0: smooth spheres; > 0 for realistic particles)")
    p.add_argument("--shear-rate", type=float, default=None, help="shear rate [1/s] (shear)")
    p.add_argument("--overwrite", action="store_true", help="replace a scene already in DIR")
    p.set_defaults(func=_run_scene)


def _run_scene(args):
    from .scenes import run_scene

    params = {"preset": args.preset, "n_particles": args.particles, "eps_s": args.eps_s,
              "restitution": args.restitution, "friction": args.friction, "shear_rate": args.shear_rate}
    params = {k: v for k, v in params.items() if v is not None}
    meta = run_scene(args.scene, args.output, engine=args.engine, overwrite=args.overwrite, **params)
    print(f"{meta['engine_version'] or meta['engine']}: wrote {meta['dump'] or meta['script']} and "
          f"{os.path.join(args.output, 'scene.json')}")
    return 0


def _add_accuracy(sub):
    p = sub.add_parser("accuracy", help="error of every criterion and of p against run time, per mapping",
                       description="Analyse the analytic synthetic scenes over a sweep of cells per axis, "
                                   "particles per cell, frames and mapping; write CSV + netCDF tables, a "
                                   "log-log plot of error against wall time and, with --report, the "
                                   "recommendation (docs/accuracy.md).")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="directory for the tables and the plot")
    p.add_argument("--report", default=None, metavar="FILE.md", help="write the recommendation here")
    p.add_argument("--quick", action="store_true", help="a tiny sweep (one scene, two grids) for smoke tests")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_run_accuracy)


def _run_accuracy(args):
    from .accuracy import accuracy

    if os.path.exists(args.output) and not os.path.isdir(args.output):  # checked before the sweep runs
        raise NeqdiagError(f"{args.output}: -o names a folder, and this is a file")
    if args.report:
        _check_outputs([args.report], [], True)
    _check_writable_folder(os.path.join(args.output, "accuracy.csv"))
    cmd = "neqdiag accuracy -o " + args.output + (f" --report {args.report}" if args.report else "") + (
        " --quick" if args.quick else "") + (f" --seed {args.seed}" if args.seed else "")  # the report reruns it
    out = accuracy(args.output, quick=args.quick, report=args.report, seed=args.seed, command=cmd,
                   progress=lambda line: print(line, file=sys.stderr))
    print(f"{out['rows']} rows; wrote " + ", ".join(out[k] for k in ("csv", "netcdf", "figure", "report") if k in out))
    return 0


def build_parser():
    parser = _Parser(prog="neqdiag", description="Continuum-validity diagnostics for DEM particle dumps.")
    parser.add_argument("-V", "--version", action="version",
                        version=f"neqdiag {__version__} ({os.path.dirname(__file__)}, Python {sys.version.split()[0]})")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    _add_analyze(sub)
    _add_convert(sub)
    _add_info(sub)
    _add_synth(sub)
    _add_scene(sub)
    _add_accuracy(sub)
    return parser


# the parts of a warning that change from frame to frame (frame and line numbers, counts, values, the
# step in a file's name): warnings equal but for them are one warning repeated
_VARYING = re.compile(r"[-+]?\d+(\.\d*)?([eE][-+]?\d+)?")


def _warning_printer():
    """``warnings.showwarning`` for one command: each message once (the same warning reached from two
    places, e.g. the frame index and the read, or the planner of --workers, would print twice), and a
    warning given for every frame (mass weighting without masses, eps_s > 1 in a few cells) printed for
    the first only; ``repeats()`` lists those held back, for one closing line each."""
    shown = {}  # the warning's shape -> [its first text, the other texts held back]

    def show(message, category, filename, lineno, file=None, line=None):
        text = f"neqdiag: warning: {message}"
        shape = _VARYING.sub("#", text)
        seen = shown.get(shape)
        if seen is None:
            shown[shape] = [text, set()]
            from .progress import clear_line

            clear_line()  # on a line of its own, not after a progress line's text
            print(text, file=sys.stderr)
        elif text != seen[0]:
            seen[1].add(text)

    show.repeats = lambda: [(first, len(more)) for first, more in shown.values() if more]
    return show


def _tell_repeats(show):
    """One closing line for each warning held back; told once (before an error line, which ends the output)."""
    held, show.repeats = show.repeats(), list
    for first, n in held:
        head = first[len("neqdiag: warning: "):].split(": ", 1)[-1]  # without its file and frame
        head = head if len(head) <= 70 else head[:67] + "..."
        print(f"neqdiag: warning: the same warning ({head!r}) came {n} more time(s), for other frames or files",
              file=sys.stderr)


def main(argv=None):
    """Entry point; returns the exit status (0 ok, 2 user error)."""
    parser = build_parser()
    debug = argv is not None and "--debug" in argv or argv is None and "--debug" in sys.argv[1:]
    old = warnings.showwarning
    warnings.showwarning = show = _warning_printer()
    args = None  # (an interrupt while the arguments are parsed)
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        return args.func(args)
    except NeqdiagError as exc:
        if debug:
            raise
        _tell_repeats(show)
        print(f"neqdiag: error: {exc}".replace("\n", " "), file=sys.stderr)
        return 2
    except MemoryError as exc:  # a grid or a file too large for this machine: one line, not numpy's traceback
        if debug:
            raise
        _tell_repeats(show)
        print(f"neqdiag: error: out of memory ({str(exc) or 'an allocation failed'}); use fewer cells or smaller "
              "inputs", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM: no traceback; an analysis has kept its complete frames
        if debug:
            raise
        how = f"terminated ({exc.name})" if isinstance(exc, Terminated) else "interrupted"
        print(f"neqdiag: {how}{_kept(args)}", file=sys.stderr)
        return 128 + exc.signum if isinstance(exc, Terminated) else 130
    finally:
        warnings.showwarning = old
        _tell_repeats(show)


def _named_part(message, writer):
    """A worker failure's message with the run's own partial file for its placeholder ``OUT.nc.part``, or, where
    no frame was written, saying so instead of what it would keep."""
    from .parallel import KEPT

    if writer.n_done:
        return message.replace("OUT.nc.part", writer.part)
    return message.replace(KEPT, "no frame was written yet")


def _kept(args):
    """What an interrupted command leaves: an analysis's frames written so far, named where there are some."""
    out = getattr(args, "output", None)
    if getattr(args, "command", None) != "analyze" or not isinstance(out, str):
        return ""
    if os.path.exists(out + ".part"):
        return (f" (the frames written so far are kept in {out}.part: the same command with --resume continues "
                "from there)")
    return " (no frame was written yet)"


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP (``timeout``, ``kill``, a batch scheduler's end of the job, a closed terminal), raised
    in the main thread as Ctrl-C's KeyboardInterrupt is, so that the same clean-up runs.

    Python's default for SIGTERM ends the process at once: the netCDF file was then never closed, and
    HDF5's metadata of the frame being written could leave a frame already marked complete unreadable
    (about one kill in 30, a reviewer found), so the run could not be resumed.
    """

    def __init__(self, signum):
        import signal

        super().__init__(signum)
        self.signum = signum
        self.name = signal.Signals(signum).name


_signals = []  # the stop signals received (Ctrl-C, SIGTERM, SIGHUP), in order


def _on_stop_signal(signum, frame):
    """The first stop signal raises (KeyboardInterrupt for Ctrl-C, :class:`Terminated` for the others): the run
    stops cleanly, its complete frames kept. A second one while it stops is let pass: pressing Ctrl-C again
    broke that clean-up half way (a worker pool's shutdown: the run hung, waiting for a worker that waited
    for a task; or tracebacks). A third ends the process at once."""
    import signal

    _signals.append(signum)
    if len(_signals) == 1:
        raise KeyboardInterrupt if signum == signal.SIGINT else Terminated(signum)
    if len(_signals) >= 3:
        os.write(2, b"neqdiag: stopped at once (a third stop signal): the frame being written may be damaged; "
                    b"if --resume refuses the .part file, rerun without it\n")
        os._exit(128 + signum)


def _catch_termination():
    """Ctrl-C, SIGTERM and SIGHUP go to :func:`_on_stop_signal` in this (the main) thread; worker processes
    ignore Ctrl-C and put the default back for the others (:func:`neqdiag.parallel._worker_init`): they
    stop at once or are stopped by their parent, which cleans up."""
    import signal

    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is None:
            continue
        if signal.getsignal(sig) in (signal.SIG_DFL, signal.default_int_handler):  # (nohup's SIG_IGN is kept)
            signal.signal(sig, _on_stop_signal)


def _console():
    from ._alloc import fixed_mmap_threshold

    fixed_mmap_threshold()  # a long run's peak memory stays that of one frame (see neqdiag._alloc)
    _catch_termination()
    try:
        status = main()
        if sys.stdout is not None:  # None where the process started with its stdout closed (>&-)
            sys.stdout.flush()  # here, where a closed pipe can still be told from a failure
    except KeyboardInterrupt as exc:  # Ctrl-C outside main's own handler (its imports, the last flush)
        print("neqdiag: interrupted", file=sys.stderr)
        status = 128 + exc.signum if isinstance(exc, Terminated) else 130
    except BrokenPipeError:
        # the reader of the output went away (``neqdiag info dumps* | head``): stop quietly, as a tool
        # killed by SIGPIPE does; what Python would still flush at exit goes nowhere
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        status = 141
    except BaseException:  # an error main lets through (--debug re-raises): where the exit would hang, said here
        if getattr(sys.modules.get("neqdiag.parallel"), "_STUCK", False):
            import traceback

            traceback.print_exc()
            sys.modules["neqdiag.parallel"].leave_if_stuck(1)
        raise
    if "neqdiag.parallel" in sys.modules:  # a broken worker pool whose thread would block the exit
        sys.modules["neqdiag.parallel"].leave_if_stuck(status)
    sys.exit(status)


if __name__ == "__main__":
    _console()
