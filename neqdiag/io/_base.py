"""The protocol shared by readers that index their frames."""

__all__ = ["IndexedReader"]


class IndexedReader:
    """Base of readers with a frame index.

    Subclasses define ``index()`` (a list of ``FrameInfo``, one per frame)
    and ``_frame(info)`` (the Snapshot of one indexed frame). Iterating reads
    every frame; ``read(frames)`` reads the given index entries only, which is
    how ``--frames`` and the parallel runner skip what they do not need.
    """

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Release open files (nothing by default)."""

    def __iter__(self):
        return self.read()

    def read(self, frames=None):
        """Yield snapshots: every frame, or the index entries ``frames``, in order."""
        for info in self.index() if frames is None else frames:
            yield self._frame(info)

    def first_timestep(self):
        return self.index()[0].timestep

    def time_of(self, info):
        """Time of an indexed frame [s]."""
        return info.time
