"""Find and run the DEM engines: LIGGGHTS-PUBLIC (``liggghts``) and LAMMPS (``lmp``).

LIGGGHTS comes from the Debian/Ubuntu package ``liggghts`` (3.8.0); LAMMPS
from PyPI (``pip install "neqdiag[dem]"``, i.e. ``lammps[mpi]``), whose
wheel installs an ``lmp`` launcher next to the Python interpreter. Both run
serially in a subprocess, so a crash of the engine cannot take neqdiag down.
"""

import os
import re
import shutil
import subprocess
import sys

from ..errors import NeqdiagError

__all__ = ["ENGINES", "find_engine", "engine_version", "run_engine", "INSTALL_HINT"]

ENGINES = ("liggghts", "lammps")

INSTALL_HINT = {
    "liggghts": "install LIGGGHTS-PUBLIC 3.8.0 with `apt-get install liggghts` (Debian/Ubuntu)",
    "lammps": 'install LAMMPS with `pip install "neqdiag[dem]"` (the PyPI wheel lammps[mpi])',
}


def _executable(engine):
    if engine == "liggghts":
        return shutil.which("liggghts")
    # the lammps wheel puts `lmp` beside the interpreter of its environment
    here = os.path.join(os.path.dirname(sys.executable), "lmp")
    return here if os.access(here, os.X_OK) else shutil.which("lmp")


def find_engine(engine=None):
    """Name and executable of the engine to use.

    ``engine=None`` picks the first installed of LIGGGHTS, LAMMPS. Raises
    :class:`NeqdiagError` saying how to install one when none is found.
    """
    if engine is not None and engine not in ENGINES:
        raise NeqdiagError(f"unknown DEM engine {engine!r}; expected one of {', '.join(ENGINES)}")
    for name in (engine,) if engine else ENGINES:
        exe = _executable(name)
        if exe:
            return name, exe
    if engine:
        raise NeqdiagError(f"the DEM engine {engine} is not installed; {INSTALL_HINT[engine]}")
    raise NeqdiagError("no DEM engine is installed; " + " or ".join(INSTALL_HINT[e] for e in ENGINES))


def engine_version(log_path):
    """The version line an engine printed at the top of its log ('' if absent)."""
    try:
        with open(log_path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if re.match(r"\s*(LIGGGHTS|LAMMPS) \(", line):
                    return line.strip()
    except OSError:
        pass
    return ""


def run_engine(engine, script, directory, *, log="log.engine", timeout=None):
    """Run ``script`` (a file in ``directory``) with ``engine``; return the log path.

    The run's standard output is discarded (``-screen /dev/null``: LIGGGHTS
    3.8.0 segfaults with ``-screen none``); on failure the last lines of the
    log are quoted in the :class:`NeqdiagError`.
    """
    name, exe = find_engine(engine)
    cmd = [exe, "-in", os.path.basename(script), "-log", log, "-screen", os.devnull]
    try:
        proc = subprocess.run(cmd, cwd=directory, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise NeqdiagError(f"{name} did not finish {script} within {timeout} s") from None
    log_path = os.path.join(directory, log)
    if proc.returncode != 0:
        tail = ""
        if os.path.exists(log_path):
            with open(log_path, errors="replace") as fh:
                tail = " | ".join(line.strip() for line in fh.readlines()[-6:])
        raise NeqdiagError(f"{name} failed on {script} (exit {proc.returncode}): {tail or proc.stderr[-500:]}")
    return log_path
