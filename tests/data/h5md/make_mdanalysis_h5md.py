"""Write an H5MD file with MDAnalysis's H5MDWriter (another H5MD implementation than neqdiag's).

Source: the id-sorted LAMMPS shear dump ../lammps/dump.shear.sorted.lammps (300 particles,
7 frames, SI), read here with numpy alone. Its triclinic frames are mapped into the orthogonal
cell first (x wrapped modulo lx, as neqdiag does), so the H5MD box is orthogonal.
MDAnalysis works in Angstrom and ps; the file is written in nm, nm/ps and ps, so reading it
back exercises the H5MD `unit` attributes. MDAnalysis stores no particle diameter.

Run from this folder:  python make_mdanalysis_h5md.py   (needs MDAnalysis and h5py)
"""
import os

import MDAnalysis as mda
import numpy as np
from MDAnalysis.coordinates.memory import MemoryReader

HERE = os.path.dirname(os.path.abspath(__file__))
M_TO_A, MPS_TO_APS = 1e10, 1e10 * 1e-12  # m -> Angstrom, m/s -> Angstrom/ps


def read_dump(path):
    lines = open(path).read().split("\n")
    frames, k = [], 0
    while k < len(lines):
        if not lines[k].startswith("ITEM: TIMESTEP"):
            k += 1
            continue
        step, n = int(lines[k + 1]), int(lines[k + 3])
        bounds = np.array([lines[k + 5 + i].split() for i in range(3)], float)
        cols = lines[k + 8].split()[2:]
        rows = np.array([ln.split() for ln in lines[k + 9: k + 9 + n]], float)
        frames.append((step, bounds, {c: rows[:, i] for i, c in enumerate(cols)}))
        k += 9 + n
    return frames


def main():
    frames = read_dump(os.path.join(HERE, "..", "lammps", "dump.shear.sorted.lammps"))
    n = len(frames[0][2]["id"])
    pos, vel, dims = [], [], []
    for step, b, c in frames:
        xy = b[0, 2]
        lx = (b[0, 1] - max(0.0, xy)) - (b[0, 0] - min(0.0, xy))
        ly, lz = b[1, 1] - b[1, 0], b[2, 1] - b[2, 0]
        x = np.mod(c["x"], lx)  # box starts at 0: wrap along the first lattice vector
        pos.append(np.column_stack([x, c["y"], c["z"]]) * M_TO_A)
        vel.append(np.column_stack([c["vx"], c["vy"], c["vz"]]) * MPS_TO_APS)
        dims.append([lx * M_TO_A, ly * M_TO_A, lz * M_TO_A, 90.0, 90.0, 90.0])
    u = mda.Universe.empty(n, trajectory=False, velocities=True)
    u.load_new(np.array(pos, np.float32), format=MemoryReader, velocities=np.array(vel, np.float32),
               dimensions=np.array(dims, np.float32), dt=2.0e9)  # 0.002 s between frames, in ps
    out = os.path.join(HERE, "shear.mdanalysis.h5md")
    with mda.Writer(out, n_atoms=n, positions=True, velocities=True, forces=False, lengthunit="nm",
                    velocityunit="nm/ps", timeunit="ps", author="neqdiag test data") as w:
        for ts in u.trajectory:
            w.write(u)
    print("MDAnalysis", mda.__version__, "wrote", out, len(frames), "frames")


if __name__ == "__main__":
    main()
