"""
A Dask worker preload for test_study.py: a study's tasks pass a gate the test moves.

``dask worker --preload test/study_gate.py`` with ``STUDY_GATE=<dir>`` in the
environment wraps ``run_batch`` (one task) in that worker only: each task takes a
ticket 0, 1, 2, ... (an ``O_EXCL`` file, unique across the worker processes);
ticket n runs once ``<dir>/limit`` holds a number above n, and meanwhile the
task writes ``waiting-<n>-<pid>``. So at most ``limit`` tasks have finished,
whatever the machine's speed, and a worker that waits has finished all its
earlier tasks: the test interrupts a study at a state it knows, not a time.
"""
import os
from pathlib import Path
import time

from rfnn_control.tools.study import study

GATE = Path(os.environ.get('STUDY_GATE', '.'))
_run_batch = study.run_batch


def set_limit(gate: Path, n: int):
    """Let tickets below ``n`` run (written atomically: a reader sees old or new)."""
    tmp = gate / f'limit.{os.getpid()}'
    tmp.write_text(str(n), encoding='utf-8')
    os.replace(tmp, gate / 'limit')


def waiting(gate: Path, at_least: int) -> set:
    """Return the pids of the workers whose task waits with a ticket >= ``at_least``."""
    marks = (p.name.split('-')[1:] for p in gate.glob('waiting-*'))
    return {int(pid) for n, pid in marks if int(n) >= at_least}


def _limit() -> int:
    try:
        return int((GATE / 'limit').read_text(encoding='utf-8'))
    except FileNotFoundError:
        return 0


def _ticket() -> int:
    n = 0
    while True:
        try:
            os.close(os.open(GATE / f'ticket-{n}', os.O_CREAT | os.O_EXCL))
            return n
        except FileExistsError:
            n += 1


def run_batch(runs, duration, divergence_limit):
    """Run ``study.run_batch`` once the gate lets this task's ticket through."""
    n = _ticket()
    if n >= _limit():
        (GATE / f'waiting-{n}-{os.getpid()}').touch()
        while n >= _limit():
            time.sleep(0.005)
    return _run_batch(runs, duration, divergence_limit)


def dask_setup(worker):
    """Wrap the worker's ``run_batch`` (called by ``--preload``; importing changes nothing)."""
    global GATE
    GATE = Path(os.environ['STUDY_GATE'])
    study.run_batch = run_batch     # what a task unpickles (functions go by module and name)
