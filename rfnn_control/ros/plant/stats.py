"""Loop statistics of the plant: counters, latency and period-jitter histograms."""
from __future__ import annotations

from collections import deque

LAT_BIN_US, LAT_BINS = 10, 5000    # histograms: 10 µs bins up to 50 ms (last = more)


def hist_percentile(hist, q: float) -> float:
    """
    Return the q-quantile (upper bin edge, µs) of a histogram; nan if empty.

    Parameters
    ----------
    hist : sequence of int
        Counts of ``LAT_BIN_US`` wide bins.
    q : float
        The quantile, 0..1.

    Returns
    -------
    float
        The upper edge of the bin holding the quantile, in µs.

    """
    total = sum(hist)
    if not total:
        return float('nan')
    need, acc = q * total, 0
    for i, n in enumerate(hist):
        acc += n
        if acc >= need:
            return (i + 1) * LAT_BIN_US
    return LAT_BINS * LAT_BIN_US


def _bin(us: float) -> int:
    return min(int(us) // LAT_BIN_US, LAT_BINS - 1)


def _fmt(values, fn, scale=1e6) -> str:
    return f"{(fn(values) * scale) if values else float('nan'):.1f}"


class LoopStats:
    """
    What the plant counts and measures while it runs.

    Latency = arrival of the answer to state k − its latest publication
    (wall; an answer before it or 10 s or more after it is not timed);
    jitter = |interval between two state publications − period| (paced
    free-running runs only).

    """

    def __init__(self):
        self.commands = 0         # commands taken as a state's answer
        self.bad = 0              # malformed / over-limit commands, never integrated
        self.unexpected = 0       # valid commands that answer no awaited state
        self.overruns = 0         # steps over one period late
        self.stale = 0            # free-running: steps applying a command > 1 step old
        self.watchdog_trips = 0   # free-running: outages the watchdog bridged (ended)
        self.last_outage = 'none'  # ... the last one: how long, from which step, how far
        self.republished = 0      # states published again (lockstep: to a joining node;
        #                           free-running: the held state 0, until it is answered)
        self.safe_steps = 0       # free-running: steps the hold limit gave the safe command
        self.watchdog_steps = 0   # free-running: steps under the watchdog's stop reaction
        self.pub_time = deque(maxlen=4096)    # (k, wall ns) of published states
        self.latency_hist = [0] * LAT_BINS
        self.jitter_hist = [0] * LAT_BINS
        self.latencies = []       # wall seconds, since the last diagnostics
        self.latency_all = [0, 0.0, 0.0]      # count, sum, max
        self._last_pub_ns = None

    def published(self, k: int, now_ns: int, period: float):
        """
        Record that state k went out at ``now_ns`` (wall ns).

        Parameters
        ----------
        k : int
            The step.
        now_ns : int
            Wall time of the publication, ns.
        period : float
            > 0: the paced period (s) the interval to the previous state is
            compared with (the jitter histogram).

        """
        if period > 0:
            if self._last_pub_ns is not None and k > 0:
                dev_us = abs((now_ns - self._last_pub_ns) * 1e-3 - period * 1e6)
                self.jitter_hist[_bin(dev_us)] += 1
            self._last_pub_ns = now_ns
        self.pub_time.append((k, now_ns))

    def answered(self, j: int, arrival_ns: int):
        """
        Record that the answer to state j arrived at ``arrival_ns`` (wall ns).

        Parameters
        ----------
        j : int
            The state answered.
        arrival_ns : int
            Wall time of the arrival, ns.

        """
        for k, t in reversed(self.pub_time):
            if k == j:
                lat = (arrival_ns - t) * 1e-9
                if not 0.0 <= lat < 10.0:
                    return
                self.latencies.append(lat)
                a = self.latency_all
                a[0] += 1
                a[1] += lat
                a[2] = max(a[2], lat)
                self.latency_hist[_bin(lat * 1e6)] += 1
                return
            if k < j:
                return

    def mean_latency(self) -> float:
        """Return the run's mean command latency in seconds (0 if none)."""
        return self.latency_all[1] / max(self.latency_all[0], 1)

    def values(self) -> dict:
        """
        Return the counters and histograms as diagnostics strings.

        The latency window (``latency_mean_us`` ...) restarts after each call.

        Returns
        -------
        dict
            Key -> value, as ``diagnostic_msgs/KeyValue`` carries them.

        """
        lat, self.latencies = self.latencies, []
        a = self.latency_all
        return {
            'commands': str(self.commands),
            'bad_commands': str(self.bad),
            'unexpected_commands': str(self.unexpected),
            'overruns': str(self.overruns),
            'republished_states': str(self.republished),
            'safe_command_steps': str(self.safe_steps),
            'watchdog_steps': str(self.watchdog_steps),
            'stale_steps': str(self.stale),
            'watchdog_trips': str(self.watchdog_trips),
            'last_outage': self.last_outage,
            'period_jitter_p50_us': f'{hist_percentile(self.jitter_hist, 0.50):.0f}',
            'period_jitter_p99_us': f'{hist_percentile(self.jitter_hist, 0.99):.0f}',
            'latency_run_p50_us': f'{hist_percentile(self.latency_hist, 0.50):.0f}',
            'latency_run_p99_us': f'{hist_percentile(self.latency_hist, 0.99):.0f}',
            'latency_mean_us': _fmt(lat, lambda v: sum(v) / len(v)),
            'latency_max_us': _fmt(lat, max),
            'latency_min_us': _fmt(lat, min),
            'latency_run_mean_us': f"{(a[1] / a[0] * 1e6) if a[0] else float('nan'):.1f}",
            'latency_run_max_us': f'{a[2] * 1e6:.1f}',
        }
