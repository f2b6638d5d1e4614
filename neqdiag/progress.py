"""A one-line progress display on stderr: frames done, rate, time left.

Silent unless stderr is a terminal, and always silent with ``enabled=False``
(``--quiet``), so logs and CI output stay clean.
"""

import sys
import time

__all__ = ["Progress", "clear_line"]

_drawn = None  # the Progress whose line stands on the terminal, not ended by a newline


def clear_line():
    """Blank the progress line where one stands on the terminal: what is printed next (a warning) gets a line of
    its own instead of running on after the progress text; the next update draws the line again."""
    if _drawn is not None:
        _drawn._clear()


class Progress:
    def __init__(self, total=None, *, enabled=None, stream=None, min_interval=0.2):
        self.stream = stream or sys.stderr
        if enabled is None:
            enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.enabled = bool(enabled)
        self.total = total
        self.estimated = False  # total from the inputs' sizes: shown as ~N, and a count past it is no error
        self.done = 0
        self.t0 = time.perf_counter()
        self._last = 0.0
        self.min_interval = min_interval

    def update(self, n=1):
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < self.min_interval and self.done != self.total:
            return
        global _drawn
        self._last = now
        text = self.line(now) + " "
        self.stream.write("\r" + text)
        self.stream.flush()
        self._width, _drawn = len(text), self

    def line(self, now=None):
        elapsed = (now or time.perf_counter()) - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        total = self.total
        if total and self.estimated and self.done > total:
            total = None  # past the estimate: no time left to say
        text = (f"neqdiag: {self.done}" + (f"/{'~' if self.estimated else ''}{total}" if total else "")
                + f" frames, {rate:.2f} frames/s")
        if total and rate > 0:
            text += f", {max(total - self.done, 0) / rate:.0f} s left"
        return text

    def _clear(self):
        global _drawn
        self.stream.write("\r" + " " * getattr(self, "_width", 0) + "\r")
        self.stream.flush()
        self._last, _drawn = 0.0, None  # drawn again at the next update

    def close(self):
        global _drawn
        if _drawn is self:
            _drawn = None
        if self.enabled and self.done:
            self.stream.write("\n")
            self.stream.flush()
