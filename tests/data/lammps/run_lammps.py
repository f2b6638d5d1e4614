"""Run a LAMMPS input script with the PyPI 'lammps' wheel: python run_lammps.py in.shear

The wheel's library needs its bundled MPI on the loader path, so this script preloads it.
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
    print("LAMMPS", lmp.version())
    lmp.file(script)
    lmp.close()


if __name__ == "__main__":
    run(sys.argv[1])
