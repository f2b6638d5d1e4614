"""Coverage-guided fuzzing of the text-dump reader and the analysis with atheris (outside CI).

    pip install atheris
    python tests/data/broken/fuzz_atheris.py -max_total_time=180 -seed=1 tests/data/broken/atheris_corpus

The seed inputs are the valid bases of tests/io/test_fuzz_reader.py and the text dumps of
this folder. A crasher is any exception other than NeqdiagError, or a RuntimeWarning
(turned into an error); libFuzzer writes it to crash-<hash> and stops. Results: README.md.
"""

import os
import sys
import tempfile
import warnings

import atheris

with atheris.instrument_imports():
    import numpy as np

    from neqdiag.errors import NeqdiagError
    from neqdiag.io import iter_frames
    from neqdiag.pipeline import analyze

HERE = os.path.dirname(os.path.abspath(__file__))
PATH = os.path.join(tempfile.mkdtemp(prefix="neqdiag-atheris-"), "f.dump")


def one_input(data):
    with open(PATH, "wb") as fh:
        fh.write(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("error", RuntimeWarning)
        try:
            frames = list(iter_frames(PATH, format="lammps"))
        except NeqdiagError:
            return
        for s in frames:
            assert np.isfinite(s.positions).all() and np.isfinite(s.velocities).all()
        try:
            analyze(PATH, cells=(2, 1, 1), restitution=0.9, format="lammps", bootstrap=0)
        except NeqdiagError:
            pass


def seed_corpus(directory):
    os.makedirs(directory, exist_ok=True)
    sys.path.insert(0, os.path.join(HERE, "..", "..", "io"))
    from test_fuzz_reader import BASES

    for k, b in enumerate(BASES):
        with open(os.path.join(directory, f"base{k}"), "wb") as fh:
            fh.write(b)
    for name in os.listdir(HERE):
        if name.endswith(".dump"):
            with open(os.path.join(HERE, name), "rb") as src, open(os.path.join(directory, name), "wb") as dst:
                dst.write(src.read())


if __name__ == "__main__":
    dirs = [a for a in sys.argv[1:] if not a.startswith("-")]
    if dirs:
        seed_corpus(dirs[0])
    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()
