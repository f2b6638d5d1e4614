import os
import stat

import pytest

from neqdiag._atomic import _umask, atomic_path
from neqdiag.errors import NeqdiagError


def _write(path):
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        fh.write("{}")


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_outputs_get_the_permissions_of_a_plain_write(tmp_path, mask):
    """The temporary file is made 0600 (mkstemp); the output must have what open(path, 'w') gives:
    0666 less the umask (a summary readable beside the netCDF file), read without changing the umask."""
    old = os.umask(mask)
    try:
        assert _umask() == mask
        _write(tmp_path / "s.json")
        plain = tmp_path / "plain.json"
        plain.write_text("{}")
        assert stat.S_IMODE((tmp_path / "s.json").stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)
        assert stat.S_IMODE((tmp_path / "s.json").stat().st_mode) == 0o666 & ~mask
        assert _umask() == mask
    finally:
        os.umask(old)


def test_a_replaced_output_keeps_its_permissions(tmp_path):
    out = tmp_path / "s.json"
    out.write_text("old")
    out.chmod(0o640)
    _write(out)
    assert out.read_text() == "{}" and stat.S_IMODE(out.stat().st_mode) == 0o640


def test_an_output_that_is_no_regular_file_is_refused(tmp_path):
    """Outputs are renamed onto their name: with --overwrite that put a regular file in place of a FIFO, a socket
    or a device (``--summary /dev/null --overwrite`` as root replaced /dev/null: a probe on a private mknod).
    Refused with one line, before anything is written; the pipe stays a pipe."""
    import subprocess
    import sys

    from neqdiag.output import NetCDFFrameWriter

    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    with pytest.raises(NeqdiagError, match=r"pipe.json: is a pipe or FIFO, not a regular file: .*remove it or give "
                                           r"another name"):
        with atomic_path(fifo, overwrite=True):
            pass
    (tmp_path / "o.nc.part").mkdir()
    with pytest.raises(NeqdiagError, match=r"o.nc.part: is a directory, not a regular file"):
        NetCDFFrameWriter(tmp_path / "o.nc", overwrite=True)
    bed = os.path.join(os.path.dirname(__file__), "..", "data", "bed", "dump.bed.liggghts")
    run = subprocess.run([sys.executable, "-m", "neqdiag.cli", "analyze", bed, "--cells", "4", "1", "4",
                          "--restitution", "0.9", "-o", str(tmp_path / "b.nc"), "--summary", str(fifo), "--overwrite",
                          "--quiet"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "pipe.json: is a pipe or FIFO" in run.stderr and "Traceback" not in run.stderr
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and not (tmp_path / "b.nc").exists()
