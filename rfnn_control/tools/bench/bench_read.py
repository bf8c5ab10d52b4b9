"""
``rfnn bench read``: how fast and in how much memory a bag is read, against its floor.

The floor is rosbags iterating the same file's bytes without decoding them, in the same
run (docs/performance.md, "Reading a recording"). Each read runs in a child process, so
one read's memory cannot hide another's.
"""
from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import tempfile

from ...core.control.registry import RFNN_WDFO

_CHILD = r"""
import json, os, sys, threading, time
from pathlib import Path
import numpy as np
from rfnn_control.bag import reader
from rosbags.rosbag2 import Reader
path, what = Path(sys.argv[1]), sys.argv[2]
page = os.sysconf('SC_PAGE_SIZE')
def rss():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * page
peak, done = [rss()], threading.Event()
def sample():                     # the read's own peak (ru_maxrss also holds the imports')
    while not done.wait(0.005):
        peak.append(max(peak[-1], rss()))
before = peak[0]
threading.Thread(target=sample, daemon=True).start()
t = time.perf_counter()
if what == 'iterate':
    with Reader(path) as r:
        n = sum(1 for _ in r.messages())
    arrays = 0
else:
    rec = reader.read_bag(path)
    n = sum(rec.counts.values())
    arrays = sum(v.nbytes for v in rec.data.values() if isinstance(v, np.ndarray))
    arrays += sum(a.nbytes for t in rec.timing.values() for a in t.values())
wall = time.perf_counter() - t
done.set()
top = max(peak[-1], rss())
print(json.dumps({'wall_s': wall, 'messages': n, 'added_rss_mb': (top - before) / 2**20,
                  'arrays_mb': arrays / 2**20}))
"""


class BenchReadError(Exception):
    """A bag this benchmark cannot read; the message names it and says why."""


def _child(path: Path, what: str) -> dict:
    out = subprocess.run([sys.executable, '-c', _CHILD, str(path), what], capture_output=True,
                         text=True, check=False)
    if out.returncode != 0:
        lines = out.stderr.strip().splitlines() or ['(no message)']
        who = "rosbags' own iteration (the floor)" if what == 'iterate' else 'read_bag'
        hint = (' (the floor needs a complete rosbag2 bag: metadata.yaml and a summary; '
                "rfnn analyze reads a killed recorder's bag)" if what == 'iterate' else '')
        raise BenchReadError(f'{path}: {who} cannot read it: {lines[-1]}{hint}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def write_run_bag(duration: float, path: Path) -> Path:
    """Write an in-process Case I RFNN_WDFO run of ``duration`` simulated seconds as a bag."""
    from ...bag.writer import write_bag
    from ...core.simulation import simulate
    return write_bag(simulate('I', RFNN_WDFO, duration=duration), path)


def bench_read(duration: float = 60.0, bag: Path | None = None, repeat: int = 2) -> dict:
    """
    Read a bag as ``rfnn analyze`` does, beside rosbags' bare iteration of it.

    Parameters
    ----------
    duration : float
        Simulated seconds of the run written as the bag (when ``bag`` is None).
    bag : pathlib.Path, optional
        An existing rosbag2 directory to read instead.
    repeat : int
        Reads of each kind, alternated; the best wall time counts.

    Returns
    -------
    dict
        The bag, its size, and per kind (``iterate``, ``read_bag``) the best
        wall time, messages and added peak RSS; ``ratios``: read_bag's wall
        time over the iteration's, and its added RSS over its arrays.

    """
    with tempfile.TemporaryDirectory(prefix='rfnn-bench-read-') as tmp:
        path = Path(bag) if bag is not None else write_run_bag(duration, Path(tmp) / 'run')
        size = sum(f.stat().st_size for f in path.rglob('*') if f.is_file())
        runs = {'iterate': [], 'read_bag': []}
        for _ in range(max(1, repeat)):
            for what in runs:
                runs[what].append(_child(path, what))
        best = {w: min(r, key=lambda x: x['wall_s']) for w, r in runs.items()}
        for w, r in runs.items():
            best[w]['added_rss_mb'] = max(x['added_rss_mb'] for x in r)
        rb, it = best['read_bag'], best['iterate']
        return {'bag': str(path) if bag is not None else f'written: {duration:g} s Case I run',
                'bag_mb': size / 2**20, 'iterate': it, 'read_bag': rb,
                'ratios': {'wall_to_iteration': rb['wall_s'] / it['wall_s'],
                           'rss_to_arrays': rb['added_rss_mb'] / max(rb['arrays_mb'], 1e-9)}}


def print_read(res: dict):
    """Print :func:`bench_read`'s figures."""
    it, rb, r = res['iterate'], res['read_bag'], res['ratios']
    print(f"read: {res['bag']}, {res['bag_mb']:.0f} MB, {rb['messages']} messages")
    print(f"  rosbags iterating the bytes (floor): {it['wall_s']:.2f} s, "
          f"+{it['added_rss_mb']:.0f} MB RSS")
    print(f"  read_bag (rfnn analyze's reader):   {rb['wall_s']:.2f} s "
          f"({rb['wall_s'] / max(rb['messages'], 1) * 1e6:.1f} µs/message), "
          f"+{rb['added_rss_mb']:.0f} MB RSS for {rb['arrays_mb']:.0f} MB of arrays")
    print(f"  ratios: wall / floor {r['wall_to_iteration']:.2f}, "
          f"added RSS / arrays {r['rss_to_arrays']:.2f}")
