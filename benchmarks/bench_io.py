"""Read throughput of neqdiag's readers, against pandas' C parser in the same run.

    python benchmarks/bench_io.py [--particles 100000] [--frames 5] [--workdir DIR]

Generates (never commits) a LAMMPS `dump custom` text file of --frames frames with --particles
particles each (columns id type x y z vx vy vz radius mass, %g as LAMMPS writes), its gzip copy,
its H5MD conversion, the same frames as a LAMMPS binary dump and as one CSV table, then times:

- neqdiag text reader (headers, one numpy parse per atom block, SI Snapshot with all checks);
- the bare parse of each atom block by the C block parser the reader uses, and by np.loadtxt
  (the reader's fallback where the C parser is not built);
- pandas.read_csv(engine="c") on each atom block (pandas is a benchmark-only comparison);
- neqdiag on the .gz copy, on the H5MD file and on the binary dump;
- neqdiag's table reader and pandas.read_csv on the CSV;
- peak memory (VmHWM of a fresh process) reading 1 frame vs 50 frames of the same size.

Each timing is the best of --repeat runs. MB are 1e6 bytes of (uncompressed) file.
"""

import argparse
import gzip
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np


def write_dump(path, n, frames, seed=0):
    rng = np.random.default_rng(seed)
    with open(path, "w") as fh:
        for k in range(frames):
            fh.write(f"ITEM: TIMESTEP\n{1000 * k}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp ff\n"
                     "0 0.1\n0 0.1\n0 0.2\nITEM: ATOMS id type x y z vx vy vz radius mass\n")
            table = np.column_stack([rng.permutation(n) + 1, np.ones(n), rng.random((n, 3)) * [0.1, 0.1, 0.2],
                                     rng.normal(0, 0.1, (n, 3)), np.full(n, 2.5e-4), np.full(n, 1.63625e-7)])
            np.savetxt(fh, table, fmt=["%d", "%d"] + ["%g"] * 8)


def write_binary(path, snapshots):
    """The frames as a LAMMPS binary dump (``dump custom ... *.bin``, revision 2 of the format: magic string,
    column names, unit style; one chunk per frame), as LAMMPS's ``header_binary`` and ``write_binary`` lay
    it out (src/dump_custom.cpp), in this machine's byte order."""
    import struct

    cols = b"id type x y z vx vy vz radius mass"
    with open(path, "wb") as fh:
        for k, s in enumerate(snapshots):
            head = struct.pack("=q10siiqqi6i6di", -10, b"DUMPCUSTOM", 1, 2, s.timestep, s.n_particles, 0,
                               *([0, 0] * 2 + [1, 1]), *s.box.reshape(-1), 10)
            units = struct.pack("=i2s", 2, b"si") if k == 0 else struct.pack("=i", 0)
            table = np.column_stack([s.ids, s.attrs["types"], s.positions, s.velocities, s.diameters / 2,
                                     s.masses])
            fh.write(head + units + struct.pack(f"=bi{len(cols)}sii", 0, len(cols), cols, 1, table.size))
            fh.write(np.ascontiguousarray(table, np.float64).tobytes())


def write_csv(path, snapshots):
    """The snapshots as one CSV table with a timestep column (`%.9g`, as an in-house code's export)."""
    with open(path, "w") as fh:
        fh.write("timestep,id,x,y,z,vx,vy,vz,radius\n")
        for s in snapshots:
            table = np.column_stack([np.full(s.n_particles, s.timestep), s.ids, s.positions, s.velocities,
                                     0.5 * s.diameters])
            np.savetxt(fh, table, delimiter=",", fmt=["%d", "%d"] + ["%.9g"] * 7)


def atom_blocks(path):
    """The atom lines of every frame as bytes (for the parse-only comparisons)."""
    from neqdiag.io._stream import ByteStream
    from neqdiag.io.lammps import scan_index

    frames, _ = scan_index(path)
    out = []
    with ByteStream(path) as s:
        for f in frames:
            s.seek(f.offset)
            for _ in range(9):
                s.readline()
            out.append(s.read_lines(f.natoms)[0])
    return out


def best(fn, repeat, after=None):
    """Best wall time of ``repeat`` calls of ``fn``; ``after`` (untimed) runs after each call."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
        if after is not None:
            after()
    return min(times)


def peak_rss_mb(path, passes=1):
    # VmHWM of the child's own address space: ru_maxrss would carry over the parent's high-water
    # mark through fork + exec on Linux
    code = ("import sys\nfrom neqdiag.io import iter_frames\nn = 0\n"
            "for _ in range(int(sys.argv[2])):\n"
            "    for s in iter_frames(sys.argv[1]):\n        n += s.n_particles\n"
            "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
            "print(int(hwm.split()[1]) / 1024)")
    out = subprocess.run([sys.executable, "-c", code, path, str(passes)], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--memory-particles", type=int, default=20_000)
    ap.add_argument("--workdir", default=None)
    args = ap.parse_args()

    import pandas as pd

    from neqdiag.io import iter_frames
    from neqdiag.io._parse import HAVE_FAST_PARSER, parse_table
    from neqdiag.io.h5md import write_h5md

    work = args.workdir or tempfile.mkdtemp(prefix="neqdiag-bench-")
    os.makedirs(work, exist_ok=True)
    txt, gz, h5, binary = (os.path.join(work, f) for f in ("bench.dump", "bench.dump.gz", "bench.h5", "bench.bin"))
    write_dump(txt, args.particles, args.frames)
    with open(txt, "rb") as src, gzip.open(gz, "wb", compresslevel=6) as dst:
        dst.write(src.read())
    write_h5md(h5, iter_frames(txt))
    write_binary(binary, iter_frames(txt))
    csv = os.path.join(work, "bench.csv")
    write_csv(csv, iter_frames(txt))
    mb = os.path.getsize(txt) / 1e6
    blocks = atom_blocks(txt)
    f, n = args.frames, args.particles

    def read_all(p):
        for s in iter_frames(p):
            assert s.n_particles == n

    def numpy_parse():
        for b in blocks:
            np.loadtxt(io.BytesIO(b), comments=None, quotechar=None, ndmin=2)

    def c_parse():
        for b in blocks:
            parse_table(b, n, 10)

    def pandas_parse():
        for b in blocks:
            pd.read_csv(io.BytesIO(b), sep=" ", header=None, engine="c").to_numpy()

    from neqdiag.threads import limited

    def two_threads(p):
        with limited(2):
            read_all(p)

    box = [[0.0, 1.0]] * 3  # the CSV carries no box

    def read_table():
        for s in iter_frames(csv, box=box):
            assert s.n_particles == n

    def pandas_table():
        pd.read_csv(csv, engine="c").to_numpy()

    rows = []
    for name, fn, size in (("neqdiag text reader (full Snapshot)", lambda: read_all(txt), mb),
                           ("neqdiag text reader (full Snapshot), --threads 2", lambda: two_threads(txt), mb),
                           ("C block parser on the atom blocks only", c_parse, mb),
                           ("np.loadtxt on the atom blocks only", numpy_parse, mb),
                           ("pandas read_csv(engine='c') of the atom blocks", pandas_parse, mb),
                           ("neqdiag text reader, .gz", lambda: read_all(gz), mb),
                           ("neqdiag H5MD reader", lambda: read_all(h5), os.path.getsize(h5) / 1e6),
                           ("neqdiag LAMMPS binary dump reader (.bin)", lambda: read_all(binary),
                            os.path.getsize(binary) / 1e6),
                           ("neqdiag table reader, the frames as one CSV", read_table, os.path.getsize(csv) / 1e6),
                           ("pandas read_csv(engine='c') of that CSV", pandas_table, os.path.getsize(csv) / 1e6)):
        t = best(fn, args.repeat)
        rows.append({"what": name, "seconds": t, "MB": size, "MB_per_s": size / t, "frames_per_s": f / t})

    mem = {}
    m = args.memory_particles
    for frames, passes in ((1, 1), (50, 1), (50, 4)):
        p = os.path.join(work, f"mem{frames}.dump")
        if not os.path.exists(p):
            write_dump(p, m, frames, seed=frames)
        mem[f"{frames}x{passes}"] = {"frames_read": frames * passes, "file_MB": os.path.getsize(p) / 1e6,
                                     "peak_rss_MB": peak_rss_mb(p, passes)}
    for frames in (1, 50):
        os.remove(os.path.join(work, f"mem{frames}.dump"))
    result = {
        "command": " ".join([os.path.basename(sys.executable)] + sys.argv),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                   f"{platform.system()} {platform.release()}, Python {platform.python_version()}, "
                   f"numpy {np.__version__}, pandas {pd.__version__}",
        "fast_parser_built": HAVE_FAST_PARSER, "particles_per_frame": n, "frames": f, "text_MB": mb, "rows": rows, "memory": mem,
    }
    for r in rows:
        print(f"{r['what']:48s} {r['MB_per_s']:7.1f} MB/s {r['frames_per_s']:7.2f} frames/s")
    for k, v in mem.items():
        print(f"peak RSS reading {v['frames_read']:3d} frame(s) of {m} particles (file {v['file_MB']:.0f} MB): "
              f"{v['peak_rss_MB']:.0f} MB")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
