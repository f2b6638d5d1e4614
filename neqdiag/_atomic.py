"""Write files under a temporary name and rename them when complete."""

import contextlib
import os
import stat
import tempfile

from .errors import NeqdiagError


_SPECIAL = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a pipe or FIFO"), (stat.S_ISSOCK, "a socket"),
            (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))


def check_replaceable(path):
    """Refuse an output path that exists and is no regular file (after links): an output is written under
    a temporary name and renamed onto ``path``, which would put a file in place of a device (``/dev/null``,
    as root), a pipe or a socket, and fails on a directory."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return  # absent (or unreadable: the write says why)
    kind = next((name for test, name in _SPECIAL if test(mode)), None)
    if kind is not None:
        raise NeqdiagError(f"{path}: is {kind}, not a regular file: outputs are written under a temporary name and "
                           "renamed onto their name, which would replace it; remove it or give another name")


@contextlib.contextmanager
def atomic_path(path, *, overwrite=True):
    """Yield a temporary path beside ``path``; rename it to ``path`` on success.

    On any error the temporary file is removed and ``path`` is untouched, so
    a failed or interrupted write never leaves a half-written output.
    """
    path = os.fspath(path)
    check_replaceable(path)
    if not overwrite and os.path.exists(path):
        raise NeqdiagError(f"{path}: exists; pass --overwrite (overwrite=True) to replace it")
    directory = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(directory, exist_ok=True)
    except OSError as exc:
        raise NeqdiagError(f"{path}: cannot create directory {directory}: {exc.strerror}") from None
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".part", dir=directory)
    os.close(fd)
    try:
        yield tmp
        with contextlib.suppress(OSError):  # a file system without modes (some mounts) keeps its own
            os.chmod(tmp, _mode_for(path))
        os.replace(tmp, path)
    except OSError as exc:  # writing the output failed (a full disk, no permission): no traceback
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise NeqdiagError(f"{path}: cannot write it: {exc.strerror or exc}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def _mode_for(path):
    """The permissions ``open(path, 'w')`` would give: an existing file's own, else 0666 less the umask.

    ``mkstemp`` creates its file 0600 whatever the umask: renamed as it is, a summary would be unreadable
    to the colleagues who can read the netCDF file beside it.
    """
    with contextlib.suppress(OSError):
        return stat.S_IMODE(os.stat(path).st_mode)
    return 0o666 & ~_umask()


def _umask():
    """The process's umask, read without changing it where Linux tells it (``os.umask`` sets it to read it,
    which races with files other threads create meanwhile)."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
