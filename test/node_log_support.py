"""Test helper: what a node logs, kept instead of printed (``capture``)."""
from __future__ import annotations


class Log:
    """Stands in for a node's logger: keeps (level, text)."""

    def __init__(self):
        self.lines = []

    def _log(self, level):
        return lambda text, *a, **k: self.lines.append((level, text))

    def __getattr__(self, level):
        if level in ('debug', 'info', 'warning', 'warn', 'error', 'fatal'):
            return self._log(level)
        raise AttributeError(level)

    def errors(self):
        """Return the error lines."""
        return [t for lv, t in self.lines if lv == 'error']

    def text(self, level=None) -> str:
        """Return the lines (of ``level``, if given) as one text."""
        return '\n'.join(t for lv, t in self.lines if level in (None, lv))


def capture(node, fresh=False) -> Log:
    """Collect what ``node`` logs; ``fresh``: its throttle forgets what it logged before."""
    log = Log()
    if fresh:
        node.throttle._last.clear()
        node.throttle._suppressed.clear()
    if hasattr(node, 'throttle'):
        node.throttle.logger = log
    node.get_logger = lambda: log
    return log
