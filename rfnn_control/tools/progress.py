"""
Progress of a long command: a bar on a terminal, one plain line every few seconds in a log.

Into a file or a pipe :class:`Progress` writes a whole line at most every
``RFNN_PROGRESS_EVERY`` seconds (default 10), never a carriage return, and a last line
when it is done if it wrote any.
"""
from __future__ import annotations

import os
import sys
import time

DEFAULT_EVERY = 10.0      # s between two progress lines in a log


def every_s() -> float:
    """Return the seconds between log lines: $RFNN_PROGRESS_EVERY, else 10."""
    try:
        return max(0.0, float(os.environ.get('RFNN_PROGRESS_EVERY', DEFAULT_EVERY)))
    except ValueError:
        return DEFAULT_EVERY


class Progress:
    """
    Count done work and show it: a tqdm bar on a terminal, periodic lines in a log.

    Parameters
    ----------
    total : int or None
        The work to do (None: unknown until :meth:`set` says).
    desc : str
        What is done (the line's head).
    unit : str
        The unit counted ("run", "frame", "msg").
    stream : file, optional
        Where (default stderr).
    enabled : bool
        False: show nothing.
    every : float, optional
        Seconds between log lines (default :func:`every_s`).
    scale : bool
        The bar writes 20.0k for 20000.

    """

    def __init__(self, total, desc: str, unit: str = '', *, stream=None, enabled: bool = True,
                 every: float | None = None, scale: bool = False):
        self.total, self.desc, self.unit = total, desc, unit
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.every = every_s() if every is None else every
        self.done = 0
        self.note = ''
        self.t0 = self.last = time.monotonic()
        self.lines = 0
        self.bar = None
        if enabled and _isatty(self.stream):
            from tqdm import tqdm
            self.bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream,
                            dynamic_ncols=True, leave=False, smoothing=0.05, unit_scale=scale)

    def update(self, n: int = 1, note: str | None = None) -> None:
        """Count ``n`` more done (and say what was last done, ``note``)."""
        self.set(self.done + n, note=note)

    def set(self, done: int, total: int | None = None,   # noqa: A003 (a method name)
            note: str | None = None) -> None:
        """Say that ``done`` of ``total`` (if now known) are done."""
        if total is not None:
            self.total = total
        if note is not None:
            self.note = note
        if self.bar is not None:
            if self.total is not None and self.bar.total != self.total:
                self.bar.total = self.total
            if note is not None:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(done - self.bar.n)
        self.done = done
        now = time.monotonic()
        if self.enabled and self.bar is None and now - self.last >= self.every:
            self.last = now
            self._line(now)

    def _line(self, now: float, final: bool = False) -> None:
        elapsed = now - self.t0
        unit = f' {self.unit}' if self.unit else ''
        if final:
            text = f'{self.desc}: {self.done}{unit} done in {elapsed:.0f} s'
        elif self.total:
            pct = 100.0 * self.done / self.total
            left = (elapsed * (self.total - self.done) / self.done) if self.done else None
            text = (f'{self.desc}: {self.done}/{self.total}{unit} ({pct:.0f} %), '
                    f'{elapsed:.0f} s elapsed'
                    + (f', about {left:.0f} s left' if left is not None else ''))
        else:
            text = f'{self.desc}: {self.done}{unit}, {elapsed:.0f} s elapsed'
        if self.note and not final:
            text += f'; last: {self.note}'
        print(text, file=self.stream, flush=True)
        self.lines += 1

    def close(self) -> None:
        """Remove the bar, or end the log's lines with a last one."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        elif self.enabled and self.lines:
            self._line(time.monotonic(), final=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _isatty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
