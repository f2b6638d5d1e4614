"""Write files under a temporary name and rename them when complete."""

import contextlib
import os
import tempfile

from .errors import NeqdiagError


@contextlib.contextmanager
def atomic_path(path, *, overwrite=True):
    """Yield a temporary path beside ``path``; rename it to ``path`` on success.

    On any error the temporary file is removed and ``path`` is untouched, so
    a failed or interrupted write never leaves a half-written output.
    """
    path = os.fspath(path)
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
        os.replace(tmp, path)
    except OSError as exc:  # writing the output failed (a full disk, no permission): no traceback
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise NeqdiagError(f"{path}: cannot write it: {exc.strerror or exc}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise
