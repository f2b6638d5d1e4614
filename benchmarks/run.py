"""neqdiag benchmarks: stages, end to end, against pandas and OVITO, memory, workers.

    python benchmarks/run.py            # full set (a few minutes; writes docs/benchmarks.md)
    python benchmarks/run.py --quick    # small sizes, for a smoke run

Inputs are generated in a temporary directory (nothing large is committed).
Speed is reported as ratios against baselines measured in the same run:
pandas' C parser on the same text, and OVITO's import_file +
SpatialBinningModifier on the same dumps and grid. Each timing is the best of
``--repeat`` runs.
"""

import argparse
import collections
import gzip
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

import neqdiag as nd
from neqdiag import parallel
from neqdiag.io import iter_frames
from neqdiag.io.lammps import write_lammps_dump
from neqdiag.output import NetCDFFrameWriter
from neqdiag.pipeline import _Accumulator
from neqdiag.synthetic import Hole
from neqdiag.threads import get_threads, limited

from bench_io import best  # noqa: E402  (benchmarks/ is on sys.path when this script runs)

HERE = os.path.dirname(os.path.abspath(__file__))
CRITERIA = ["I_s", "Kn_frac", "Kn_gran", "Kn_vel"]


def make_dump(path, n_particles, frames, cells, *, gz=False):
    """A bubbling-bed-like scene (hole) sampled ``frames`` times, %.9g text."""
    per_cell = n_particles / np.prod(cells)
    sc = Hole(tuple(cells), per_cell, eps_s=0.3, depth=0.8)
    snaps = []
    for k in range(frames):
        s = sc.sample(seed=k)
        s.timestep = k
        snaps.append(s)
    write_lammps_dump(path, snaps)
    if gz:
        with open(path, "rb") as src, gzip.open(path + ".gz", "wb", compresslevel=1) as dst:
            shutil.copyfileobj(src, dst)
    return sc.grid


def drain(frames):
    """Read every frame, each dropped before the next is read: as the pipeline streams them (and as
    the pandas baseline drops each frame's table); a list would keep every frame alive."""
    collections.deque(frames, maxlen=0)


def gradients_and_criteria(binned, repeat):
    """Seconds per frame of the two halves of :func:`neqdiag.compute_criteria`: the gradients of the fields
    the four criteria need (``criteria._gradients``, as compute_criteria calls it), and the rest (g0, the
    criteria and their flags), timed with the gradients handed in already made."""
    from neqdiag import criteria as cr

    needs = set().union(*(cr._NEEDS[c] for c in cr.expand_criteria(CRITERIA)))

    def grads(b):
        periodic = tuple(bool(p) for p in np.atleast_1d(b.attrs.get("periodic", (0, 0, 0))))
        return cr._gradients(b, needs, b.variables["count"].values, periodic)

    t_grad = best(lambda: [grads(b) for b in binned], repeat) / len(binned)
    made = {}
    for b in binned:  # copies: the gradients live in scratch buffers that the next call reuses
        g, bad, low = grads(b)
        made[id(b)] = ({k: v.copy() for k, v in g.items()}, bad.copy(), low.copy())
    real = cr._gradients
    cr._gradients = lambda ds, needs, count, periodic: made[id(ds)]
    try:
        t_crit = best(lambda: [nd.compute_criteria(b, restitution=0.9, criteria=CRITERIA) for b in binned],
                      repeat) / len(binned)
    finally:
        cr._gradients = real
    return t_grad, t_crit


# Samples for the reads that the H5MD / text and text / pandas ratios compare (both sides alike): a read of
# a 5-frame file takes 15-80 ms, and on this VM the best of 3 such short runs still moved by 10-20 % from
# one run of the benchmark to the next
READ_REPEAT = 7


def interleaved(fns, repeat):
    """Best wall time of each of ``fns`` over ``repeat`` rounds of one call each, alternated: this VM's speed
    drifts over minutes, and a ratio of two timings taken minutes apart would carry that drift."""
    times = [[] for _ in fns]
    for _ in range(repeat):
        for fn, t in zip(fns, times):
            t0 = time.perf_counter()
            fn()
            t.append(time.perf_counter() - t0)
    return [min(t) for t in times]


def stage_times(path, grid, repeat):
    """Seconds per frame for each stage, measured on the frames of ``path``."""
    frames = list(iter_frames(path))
    # the default: one thread
    out = {"read": best(lambda: drain(iter_frames(path)), max(repeat, READ_REPEAT)) / len(frames)}
    out["bin"] = best(lambda: [nd.bin_particles(s, grid) for s in frames], repeat) / len(frames)
    binned = [nd.bin_particles(s, grid) for s in frames]
    out["gradients"], out["criteria"] = gradients_and_criteria(binned, repeat)
    crit = [nd.compute_criteria(b, restitution=0.9, criteria=CRITERIA) for b in binned]
    from neqdiag.io.checks import cell_theta_floor
    from neqdiag.noise import floor_fields

    out["precision floor"] = best(lambda: [cell_theta_floor(s, grid) for s in frames], repeat) / len(frames)
    out["noise floors"] = best(lambda: [floor_fields(b, c, CRITERIA, restitution=0.9)
                                        for b, c in zip(binned, crit)], repeat) / len(frames)
    import xarray as xr

    merged = [xr.merge([b, c], combine_attrs="override") for b, c in zip(binned, crit)]

    def stats():
        acc = _Accumulator(nd.criteria.expand_criteria(CRITERIA), 0.1, 10.0)
        for m in merged:
            acc.add(m)

    out["statistics"] = best(stats, repeat) / len(frames)

    def write():
        target = path + ".bench.nc"
        w = NetCDFFrameWriter(target, overwrite=True)
        for m in merged:
            w.write(m, time=0.0, timestep=0)
        w.close(success=True)
        os.remove(target)

    out["write"] = best(write, repeat) / len(frames)
    return out


MULTI = max(2, min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 2))  # --threads N


def read_threads(path, frames, repeat, n=MULTI):
    """Seconds per frame reading ``path`` (``frames`` frames) streamed with ``n`` parsing threads."""
    with limited(n):
        return best(lambda: drain(iter_frames(path)), repeat) / frames


def end_to_end_inprocess(path, cells, workers=1, read_ahead=False, threads=None, parent_helps=True):
    """dump -> four criteria -> PDFs -> netCDF + JSON through the public API, in this process
    (``read_ahead``: the next frame parsed in a second thread; off by default; ``threads``: the
    parsing threads per frame, None: the default; ``parent_helps=False``: ``workers`` worker processes
    beside a parent that only gathers and writes, the design before the parent took a share)."""
    from neqdiag.pipeline import analyze, write_summary

    d = tempfile.mkdtemp(dir=os.path.dirname(os.path.abspath(path)))  # beside the input: removed with it

    def run():
        # a fresh folder each time, as a user's run writes new files (replacing the previous
        # run's 30 MB output would add the file system's cost of freeing it)
        out = tempfile.mkdtemp(dir=d)
        w = NetCDFFrameWriter(os.path.join(out, "o.nc"))
        parallel.PARENT_HELPS = parent_helps
        try:
            _, summary = analyze(path, cells=tuple(cells), restitution=0.9, criteria=CRITERIA, writer=w,
                                 workers=workers, read_ahead=read_ahead, threads=threads)
        finally:
            parallel.PARENT_HELPS = True
        w.close(success=True)
        write_summary(summary, os.path.join(out, "o.json"))

    def clean():
        # Called between timed runs, untimed. Outputs left in place pile up as dirty pages (a 50-frame
        # run writes ~300 MB): after a few GB the kernel throttles every writer to the disk's speed, and
        # the later runs of this benchmark measured 1.5x the time of the first (2.8-3.0 s instead of
        # 1.8 s on the 50-frame file), a backlog one user's run does not meet.
        for name in os.listdir(d):
            shutil.rmtree(os.path.join(d, name), ignore_errors=True)
    run.clean = clean
    return run, d


def end_to_end(path, cells, workers=1, extra=()):
    """The CLI job: dump -> four criteria -> PDFs -> netCDF + JSON, in a fresh process."""
    d = tempfile.mkdtemp()
    cmd = [sys.executable, "-m", "neqdiag.cli", "analyze", path, "--cells", *map(str, cells), "--restitution",
           "0.9", "-o", os.path.join(d, "o.nc"), "--summary", os.path.join(d, "o.json"), "--quiet",
           "--workers", str(workers), *extra]
    # GNU time reports the peak RSS of its own (small) child; wait4 on a child forked from this
    # large benchmark process would count pages inherited from it.
    timer = shutil.which("time") or "/usr/bin/time"
    t = time.perf_counter()
    try:
        p = subprocess.run([timer, "-f", "%M", *cmd], capture_output=True, text=True)
        wall = time.perf_counter() - t
    finally:
        shutil.rmtree(d, ignore_errors=True)  # a 50-frame output is ~300 MB
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {p.stderr[-500:]}")
    return wall, int(p.stderr.strip().splitlines()[-1]) / 1024.0  # MiB


def cpu_of(run):
    """(this process's, its finished children's) CPU seconds for one call of ``run``."""
    import resource

    r0, c0 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    run()
    r1, c1 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    getattr(run, "clean", lambda: None)()
    return (r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime,
            c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime)


def python_startup():
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import neqdiag.cli, neqdiag.pipeline, xarray, netCDF4"], check=True)
    return time.perf_counter() - t


def pandas_read(path, frames_meta):
    import pandas as pd

    def run():
        with open(path, "rb") as fh:
            for n, skip in frames_meta:
                fh.seek(skip)
                pd.read_csv(fh, sep=" ", header=None, nrows=n, engine="c").to_numpy()
    return run


def frame_offsets(path):
    """(n atoms, byte offset of the atom block) per frame, by a plain scan."""
    meta = []
    with open(path, "rb") as fh:
        while True:
            line = fh.readline()
            if not line:
                return meta
            if line.startswith(b"ITEM: NUMBER OF ATOMS"):
                n = int(fh.readline())
            if line.startswith(b"ITEM: ATOMS"):
                meta.append((n, fh.tell()))
                for _ in range(n):
                    fh.readline()


def ovito_read_bin(path, cells):
    from ovito.io import import_file
    from ovito.modifiers import SpatialBinningModifier

    def run():
        pipe = import_file(path)
        for prop in ("Velocity", "Radius"):
            pipe.modifiers.append(SpatialBinningModifier(
                property=prop, direction=SpatialBinningModifier.Direction.XYZ, bin_count=tuple(cells),
                reduction_operation=SpatialBinningModifier.Operation.Mean))
        for f in range(pipe.source.num_frames):
            pipe.compute(f).grids["binning"]
    return run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(HERE, "results.json"))
    ap.add_argument("--only-batch", action="store_true",
                    help="rerun only the memory and workers measurements, keeping the cases of --out")
    args = ap.parse_args(argv)
    n100k, n1m = (20_000, 100_000) if args.quick else (100_000, 1_000_000)
    nframes50 = 10 if args.quick else 50
    tmp = tempfile.mkdtemp(prefix="neqdiag-bench-")
    res = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                       "fast_parser": nd.io._parse.HAVE_FAST_PARSER if hasattr(nd.io, "_parse") else False},
           "cases": []}
    try:
        from neqdiag.io import _parse  # noqa: F401

        res["machine"]["fast_parser"] = _parse.HAVE_FAST_PARSER
        res["startup_s"] = python_startup()
        if args.only_batch:
            with open(args.out) as fh:
                old = json.load(fh)
            res["cases"], res["startup_s"] = old["cases"], old["startup_s"]
        for label, n, cells, frames in [] if args.only_batch else [
            ("100k, 3D 30x30x30", n100k, (30, 30, 30), 5),
            ("100k, pseudo-2D 180x30x1", n100k, (180, 30, 1), 5),
            ("1M, 3D 60x60x60", n1m, (60, 60, 60), 2),
            ("1M, pseudo-2D 180x30x1", n1m, (180, 30, 1), 2),
        ]:
            path = os.path.join(tmp, f"case{len(res['cases'])}.dump")
            grid = make_dump(path, n, frames, cells, gz=True)
            size = os.path.getsize(path)
            case = {"case": label, "particles": n, "frames": frames, "cells": list(cells), "MB": size / 1e6}
            case["stages_s_per_frame"] = stage_times(path, grid, args.repeat)
            case["read_threads_s_per_frame"] = read_threads(path, frames, max(args.repeat, READ_REPEAT))
            case["read_gz_s_per_frame"] = best(lambda: drain(iter_frames(path + ".gz")), args.repeat) / frames
            meta = frame_offsets(path)
            case["pandas_read_s_per_frame"] = best(pandas_read(path, meta), max(args.repeat, READ_REPEAT)) / frames
            case["ovito_read_bin_s"] = best(ovito_read_bin(path, cells), args.repeat)
            run, d = end_to_end_inprocess(path, cells)
            run()  # warm: imports (xarray probes dask on first use), page cache
            run.clean()
            case["neqdiag_end_to_end_s"] = best(run, args.repeat, after=run.clean)
            shutil.rmtree(d)
            run, d = end_to_end_inprocess(path, cells, threads=MULTI)
            case["neqdiag_end_to_end_threads_s"] = best(run, args.repeat, after=run.clean)
            shutil.rmtree(d)
            run, d = end_to_end_inprocess(path, cells, read_ahead=True)
            case["neqdiag_end_to_end_read_ahead_s"] = best(run, args.repeat, after=run.clean)
            shutil.rmtree(d)
            if frames > 2:
                run, d = end_to_end_inprocess(path, cells, workers=2)
                case["neqdiag_end_to_end_2_workers_s"] = best(run, args.repeat, after=run.clean)
                shutil.rmtree(d)
            case["neqdiag_cli_fresh_process_s"] = min(end_to_end(path, cells)[0] for _ in range(args.repeat))
            from neqdiag.io.h5md import write_h5md

            h5 = path + ".h5"
            write_h5md(h5, iter_frames(path))
            case["h5md_MB"] = os.path.getsize(h5) / 1e6
            # the H5MD / text ratio from reads of the two files alternated (the stage table's read ran minutes before)
            t_text, t_h5 = interleaved((lambda: drain(iter_frames(path)), lambda: drain(iter_frames(h5))),
                                       max(args.repeat, READ_REPEAT))
            case["read_h5md_s_per_frame"], case["read_text_beside_h5md_s_per_frame"] = t_h5 / frames, t_text / frames
            run, d = end_to_end_inprocess(h5, cells)
            run()
            run.clean()
            case["neqdiag_end_to_end_h5md_s"] = best(run, args.repeat, after=run.clean)
            shutil.rmtree(d)
            res["cases"].append(case)
            print(json.dumps(case, indent=1), flush=True)
        # memory and workers: 1 vs 50 frames of the same size
        p1 = os.path.join(tmp, "one.dump")
        p50 = os.path.join(tmp, "fifty.dump")
        cells = (30, 30, 30)
        make_dump(p1, n100k, 1, cells)
        make_dump(p50, n100k, nframes50, cells)
        w1, rss1 = end_to_end(p1, cells)  # the default: one thread
        w50, rss50 = end_to_end(p50, cells)
        _, rss1_ra = end_to_end(p1, cells, extra=["--read-ahead"])
        _, rss50_ra = end_to_end(p50, cells, extra=["--read-ahead"])
        res["memory"] = {"rss_MiB_1_frame": rss1, "rss_MiB_50_frames": rss50, "wall_1": w1, "wall_50": w50,
                         "rss_MiB_1_frame_read_ahead": rss1_ra, "rss_MiB_50_frames_read_ahead": rss50_ra}
        one, d1 = end_to_end_inprocess(p50, cells, workers=1)
        auto, d3 = end_to_end_inprocess(p50, cells, workers=1, threads=MULTI)
        ahead, d0 = end_to_end_inprocess(p50, cells, workers=1, read_ahead=True)
        two, d2 = end_to_end_inprocess(p50, cells, workers=2)
        two_before, d4 = end_to_end_inprocess(p50, cells, workers=2, parent_helps=False)
        one()
        one.clean()
        # interleaved (one process, with --threads N, read-ahead, two workers; repeat), best of each: this
        # shared VM's speed drifts over minutes, and blocks of runs would compare different machine states
        t1, ta, t0, t2, t2b = (min(v) for v in zip(*[[best(f, 1, after=f.clean)
                                                      for f in (one, auto, ahead, two, two_before)]
                                                 for _ in range(args.repeat)]))
        res["workers"] = {"wall_1_worker": t1, "wall_2_workers": t2, "speedup": t1 / t2,
                          "wall_2_workers_parent_only_writes": t2b,
                          "wall_1_process_threads": ta, "speedup_vs_threads": ta / t2, "threads": MULTI,
                          "default_threads": get_threads(),
                          "wall_1_process_read_ahead": t0, "speedup_vs_read_ahead": t0 / t2,
                          "cpu_1_worker_s": cpu_of(one)[0], "cpu_1_process_threads_s": cpu_of(auto)[0],
                          "cpu_1_process_read_ahead_s": cpu_of(ahead)[0]}
        res["workers"]["cpu_2_workers_parent_s"], res["workers"]["cpu_2_workers_workers_s"] = cpu_of(two)
        for d in (d0, d1, d2, d3, d4):
            shutil.rmtree(d)
        res["ovito_50_frames_s"] = best(ovito_read_bin(p50, cells), args.repeat)
        from neqdiag.io.h5md import write_h5md

        write_h5md(p50 + ".h5", iter_frames(p50))
        nr = max(args.repeat, READ_REPEAT)
        t_text, t_h5 = interleaved((lambda: drain(iter_frames(p50)), lambda: drain(iter_frames(p50 + ".h5"))), nr)
        res["read_50_frames_s"] = {"text": t_text, "h5md": t_h5}
        with limited(MULTI):
            res["read_50_frames_s"]["text_threads"] = best(lambda: drain(iter_frames(p50)), nr)
        os.remove(p50 + ".h5")
        # the same 50 frames gzipped (level 1): one process, and --workers 2 (a compressed file is read in
        # one pass, by the parent where it is large; before, its tasks each decompressed it from the start)
        with open(p50, "rb") as src, gzip.open(p50 + ".gz", "wb", compresslevel=1) as dst:
            shutil.copyfileobj(src, dst)
        gz_one, d5 = end_to_end_inprocess(p50 + ".gz", cells)
        gz_two, d6 = end_to_end_inprocess(p50 + ".gz", cells, workers=2)
        res["gz_50_frames_s"] = {"1_process": best(gz_one, args.repeat, after=gz_one.clean),
                                 "2_workers": best(gz_two, args.repeat, after=gz_two.clean),
                                 "MB": os.path.getsize(p50 + ".gz") / 1e6}
        for d in (d5, d6):
            shutil.rmtree(d)
        os.remove(p50 + ".gz")
        res["frames_in_multi_frame_case"] = nframes50
        print(json.dumps({k: res[k] for k in ("memory", "workers", "ovito_50_frames_s")}, indent=1))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=1)
    from report import write_report

    write_report(res, os.path.join(HERE, "..", "docs", "benchmarks.md"), " ".join(["python benchmarks/run.py"] + (argv or sys.argv[1:])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
