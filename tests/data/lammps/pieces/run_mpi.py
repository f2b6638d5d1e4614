"""Run a LAMMPS input script with the PyPI 'lammps' wheel, serially or under its MPI:

    python run_mpi.py in.restart
    mpirun -np 3 python run_mpi.py in.pieces      # the wheel's mpirun (LD_LIBRARY_PATH=$VENV/lib)

The wheel's library needs its bundled MPI on the loader path, so this script preloads it, and it
finalizes MPI at the end (else mpirun reports the ranks as killed).
"""
import ctypes
import os
import sys


def run(script):
    lib = os.path.join(sys.prefix, "lib", "libmpi.so.12")
    if os.path.exists(lib):
        ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
    from lammps import lammps

    lmp = lammps(cmdargs=["-nocite", "-log", "log." + script[3:] + ".lammps", "-screen", "none"])
    lmp.file(script)
    lmp.close()
    lmp.finalize()


if __name__ == "__main__":
    run(sys.argv[1])
