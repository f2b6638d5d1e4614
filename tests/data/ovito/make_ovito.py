"""Regenerate the OVITO exports of two bundled dumps (``pip install ovito``; run from this folder).

OVITO 3.x writes every box of a LAMMPS dump, rectangular ones too, as ``ITEM: BOX BOUNDS abc origin``
(LAMMPS's general triclinic form): tests/io/test_lammps_general_box.py reads these files against the
originals. Made with OVITO 3.17.2; gzip level 9 without a name or time stamp, so a rerun gives the same bytes.
"""

import gzip
import os

from ovito.io import export_file, import_file

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..")
NAMES = {"id": "Particle Identifier", "type": "Particle Type", "x": "Position.X", "y": "Position.Y",
         "z": "Position.Z", "vx": "Velocity.X", "vy": "Velocity.Y", "vz": "Velocity.Z", "radius": "Radius",
         "mass": "Mass"}
CASES = {
    "dump.insert.ovito.gz": ("liggghts/dump.insert.liggghts",
                             ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius", "mass"]),
    "dump.shear.ovito.gz": ("lammps/dump.shear.lammps", ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]),
}


def main():
    for name, (src, columns) in CASES.items():
        plain = os.path.join(HERE, name[:-3])
        export_file(import_file(os.path.join(DATA, src)), plain, "lammps/dump",
                    columns=[NAMES[c] for c in columns], multiple_frames=True)
        with open(plain, "rb") as fh, open(os.path.join(HERE, name), "wb") as raw:
            with gzip.GzipFile(filename="", mode="wb", fileobj=raw, compresslevel=9, mtime=0) as gz:
                gz.write(fh.read())
        os.remove(plain)


if __name__ == "__main__":
    main()
