"""
Rate-limited logging for nodes that run at 1 kHz.

rclpy's ``throttle_duration_sec`` walks the caller's frames with ``inspect`` on
every call, throttled or not (~1 ms each): at 1 kHz that alone stalls a node,
so ``Throttle`` checks the time first and calls the logger at most once per
period per key, with a count of what it held back.
"""
from __future__ import annotations

import time


class Throttle:
    """
    Rate-limited logging per key.

    ``throttle(level, key, message)`` logs ``message`` (a string, or a
    callable returning one, built only when logged) at ``level`` unless the
    same ``key`` was logged less than ``period`` seconds ago.
    """

    def __init__(self, logger, period: float = 1.0):
        self.logger, self.period = logger, period
        self.clock = time          # monotonic(): the time module, or a test's fake
        self._last = {}
        self._suppressed = {}

    def __call__(self, level: str, key: str, message):
        """Log ``message`` at ``level`` unless ``key`` was logged within the period."""
        now = self.clock.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        self._last[key] = now
        n = self._suppressed.pop(key, 0)
        text = message() if callable(message) else message
        if n:
            text += f' ({n} more like this in the last {now - last:.1f} s)'
        _EMIT[level](self.logger, text)


# one call site per severity: rclpy's logger remembers the severity of each
# call site (file, line) and raises "Logger severity cannot be changed between
# calls" if one line logs at two levels, so Throttle must not call
# getattr(logger, level) from a single line
def _debug(logger, text):
    logger.debug(text)


def _info(logger, text):
    logger.info(text)


def _warning(logger, text):
    logger.warning(text)


def _error(logger, text):
    logger.error(text)


def _fatal(logger, text):
    logger.fatal(text)


_EMIT = {'debug': _debug, 'info': _info, 'warning': _warning, 'warn': _warning,
         'error': _error, 'fatal': _fatal}
