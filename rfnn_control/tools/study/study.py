"""
``rfnn study SPEC.yaml --out DIR``: thousands of runs on Dask, one row each.

Runs go out in batches to a LocalCluster or ``--scheduler``; this process appends each
finished batch to DIR/journal.jsonl and writes the tables from it, and a run's key hashes
its resolved configuration, so a rerun runs only what the journal lacks. docs/studies.md.
"""
from __future__ import annotations

import collections
from concurrent.futures import CancelledError
import csv
import json
import math
import os
from pathlib import Path
import platform
import sys
import time

from .study_spec import load_spec, resolve, resolve_config, run_key, SpecError
from ..progress import Progress
from ...core.effort import EFFORT_COLUMNS

# the numbers of a row; rms_effort_i is the applied torque, tau_*_i the commanded one
# (core/effort.py: torque, rate, high-frequency share, energy, saturation)
METRICS = ('rms_1', 'rms_2', 'max_abs_1', 'max_abs_2', 'rms_after_1', 'rms_after_2',
           'max_abs_after_1', 'max_abs_after_2', 'rms_effort_1', 'rms_effort_2'
           ) + tuple(c for c in EFFORT_COLUMNS if c != 'chatter')
TAIL = ('chatter', 'diverged', 'status', 'error', 'wall_s', 'key')
DEPENDENCIES = ('numpy', 'numba', 'yaml', 'dask', 'distributed', 'pyarrow', 'matplotlib', 'tqdm')
_DEFAULTS = {}


# -- one run, on a worker ---------------------------------------------------------

def run_one(run: dict, duration: float, divergence_limit: float) -> dict:
    """
    Run one study run and return its row (a run that raises is a row too).

    Parameters
    ----------
    run : dict
        An entry of ``Plan.runs``.
    duration : float
        Simulated seconds.
    divergence_limit : float
        |q_d − q| (rad) that ends a run as diverged.

    Returns
    -------
    dict
        The row: case, controller, path columns, draw, seed, the metrics,
        chatter, diverged, status ('ok', 'diverged' or 'error'), error, wall_s, key.

    """
    from ...core.simulation import run_metrics
    t0 = time.perf_counter()
    row = {'case': run['case'], 'controller': run['controller'], **run['columns']}
    if run.get('variant') is not None:
        row['variant'] = run['variant']
    row.update(draw=run['draw'], seed=run['seed'])
    m, status, error = dict.fromkeys(METRICS, math.nan), 'error', ''
    try:
        defaults, cases = _defaults()
        config = resolve_config(run['overrides'], defaults)
        if run_key(config, run['case'], duration, divergence_limit, cases) != run['key']:
            raise ValueError('this worker resolves the run to another configuration '
                             '(a different rfnn_control or config/paper.yaml?)')
        m = run_metrics(config, duration, run['case'], divergence_limit, cases, defaults)
        status = 'diverged' if m['diverged'] else 'ok'
    except (ArithmeticError, LookupError, RuntimeError, TypeError, ValueError) as exc:
        error = f'{type(exc).__name__}: {exc}'
    row.update({k: float(m[k]) for k in METRICS})
    row.update(chatter=bool(m.get('chatter', False)),
               diverged=bool(m.get('diverged', False)), status=status, error=error,
               wall_s=time.perf_counter() - t0, key=run['key'])
    return row


def _defaults():
    if 'config' not in _DEFAULTS:   # config/paper.yaml and cases.yaml once per process
        from ...core.params import load_cases, load_config
        _DEFAULTS.update(config=load_config(), cases=load_cases())
    return _DEFAULTS['config'], _DEFAULTS['cases']


def run_batch(runs: list, duration: float, divergence_limit: float) -> list:
    """
    Run a batch of runs (one Dask task) and return their rows, each with ``worker``.

    Parameters
    ----------
    runs : list of dict
        Entries of ``Plan.runs``.
    duration, divergence_limit : float
        As :func:`run_one`.

    Returns
    -------
    list of dict
        One row per run, in order.

    """
    try:
        from distributed import get_worker
        worker = get_worker().address
    except ValueError:            # called outside a worker (tests, benchmarks)
        worker = f'local-{os.getpid()}'
    rows = [run_one(r, duration, divergence_limit) for r in runs]
    for r in rows:
        r['worker'] = worker
    return rows


# -- the journal and the tables ------------------------------------------------------

def read_journal(path: Path) -> dict:
    """
    Return the journal's rows by key (the first row of a key wins).

    Parameters
    ----------
    path : pathlib.Path
        DIR/journal.jsonl; a torn last line (a crash mid-write) is ignored.

    Returns
    -------
    dict
        key -> row.

    """
    rows = {}
    if not path.exists():
        return rows
    with open(path, encoding='utf-8') as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            rows.setdefault(row.get('key'), row)
    return rows


def _repair(path: Path):
    """Cut a torn last line (a crash mid-write) so that appends start on a fresh line."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b'\n'):
        with open(path, 'r+b') as f:
            f.truncate(data.rfind(b'\n') + 1)


def append_journal(f, rows):
    """Append rows to the open journal and push them to disk before going on."""
    for r in rows:
        f.write(json.dumps(r) + '\n')
    f.flush()
    os.fsync(f.fileno())


def columns_of(plan) -> list:
    """Return the table's columns in order."""
    return (['case', 'controller'] + plan.path_columns + (['variant'] if plan.has_variants else [])
            + ['draw', 'seed'] + list(METRICS) + list(TAIL))


def table_rows(plan, journal: dict) -> list:
    """Return the rows of the plan's runs that the journal holds, in plan order."""
    cols = columns_of(plan)
    return [{c: journal[r['key']].get(c) for c in cols} for r in plan.runs if r['key'] in journal]


def write_tables(plan, rows: list, out: Path):
    """
    Write runs.parquet and runs.csv (atomically: a reader never sees half a table).

    Parameters
    ----------
    plan : Plan
        The study.
    rows : list of dict
        ``table_rows``.
    out : pathlib.Path
        The study directory.

    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    cols = columns_of(plan)
    data = {c: [r[c] for r in rows] for c in cols}
    table = pa.table({c: pa.array(data[c], type=_arrow_type(c, data[c], plan)) for c in cols})
    tmp = out / 'runs.parquet.tmp'
    pq.write_table(table, tmp)
    os.replace(tmp, out / 'runs.parquet')
    tmp = out / 'runs.csv.tmp'
    with open(tmp, 'w', newline='', encoding='utf-8') as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([json.dumps(r[c]) if isinstance(r[c], list) else r[c] for c in cols])
    os.replace(tmp, out / 'runs.csv')


def _arrow_type(col, values, plan):
    import pyarrow as pa
    if col in METRICS or col == 'wall_s':
        return pa.float64()
    if col in ('draw', 'seed'):
        return pa.int64()
    if col in ('diverged', 'chatter'):
        return pa.bool_()
    if col in plan.path_columns:
        sample = next((v for v in values if v is not None), None)
        for kind, arrow in ((list, pa.list_(pa.float64())), (bool, pa.bool_()),  # bool: an int
                            (int, pa.int64()), (float, pa.float64())):
            if isinstance(sample, kind):
                return arrow
    return pa.string()


# -- the study ------------------------------------------------------------------

def versions() -> dict:
    """Return the versions of the package, Python and the dependencies a run uses."""
    from importlib import metadata
    out = {'python': platform.python_version(), 'platform': platform.platform()}
    for name in ('rfnn_control',) + DEPENDENCIES:
        try:
            out[name] = metadata.version('pyyaml' if name == 'yaml' else name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def connect(scheduler: str | None, workers: int):
    """
    Return (client, cluster or None): a LocalCluster's client, or one attached to ``scheduler``.

    Parameters
    ----------
    scheduler : str or None
        ``tcp://HOST:PORT`` of a running scheduler, or None for a LocalCluster.
    workers : int
        LocalCluster worker processes (one thread each).

    Returns
    -------
    tuple
        (distributed.Client, distributed.LocalCluster or None).

    """
    import logging
    from distributed import Client, LocalCluster
    if scheduler:      # as quiet as the LocalCluster: the command reports a lost scheduler
        logging.getLogger('distributed').setLevel(logging.ERROR)
        return Client(scheduler, timeout='20s'), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=':0', silence_logs=logging.ERROR)
    return Client(cluster), cluster


def execute(plan, out: Path, client, batch: int | None = None, progress: bool = True) -> dict:
    """
    Run the plan's missing runs on ``client``'s cluster, journalling each finished batch.

    Parameters
    ----------
    plan : Plan
        The resolved study.
    out : pathlib.Path
        The study directory (journal.jsonl, runs.*, study.json, report.md).
    client : distributed.Client
        The cluster to run on.
    batch : int, optional
        Runs per task (default: enough tasks for ~8 per worker, at most 50 runs each).
    progress : bool, optional
        Show a progress bar with rate and ETA.

    Returns
    -------
    dict
        Counts and timings: runs, already_done, ran, lost, interrupted, wall_s.

    """
    from distributed import as_completed
    jpath = out / 'journal.jsonl'
    _repair(jpath)
    done = read_journal(jpath)
    todo = [r for r in plan.runs if r['key'] not in done]
    n_workers = max(1, len(client.scheduler_info().get('workers', {})))
    size = batch or max(1, min(50, len(todo) // (8 * n_workers) or 1))
    batches = [todo[i:i + size] for i in range(0, len(todo), size)]
    info = {'runs': len(plan.runs), 'already_done': len(plan.runs) - len(todo), 'ran': 0,
            'lost': 0, 'interrupted': None, 'batch': size, 'workers_seen': n_workers}
    t0 = time.perf_counter()
    slim = [[{k: v for k, v in r.items() if k != 'index'} for r in b] for b in batches]
    futures = [client.submit(run_batch, b, plan.duration, plan.divergence_limit,
                             key=f'rfnn-study-{plan.name}-{b[0]["key"]}-{len(b)}', pure=False)
               for b in slim]
    sizes = {f.key: len(b) for f, b in zip(futures, slim)}
    bar = Progress(len(todo), f'study {plan.name}', 'runs', enabled=progress)
    try:
        with open(jpath, 'a', encoding='utf-8') as journal:
            for fut in as_completed(futures):
                if fut.status == 'error':         # KilledWorker (killed too often): runs missing
                    info['lost'] += sizes[fut.key]
                    continue
                rows = fut.result()               # cancelled by a lost scheduler: raises
                append_journal(journal, rows)
                info['ran'] += len(rows)
                bar.update(len(rows))
                fut.release()
    except KeyboardInterrupt:
        info['interrupted'] = 'Ctrl-C'
    except (CancelledError, OSError, TimeoutError) as exc:
        info['interrupted'] = lost_scheduler(client, exc)
    finally:
        bar.close()
        if info['interrupted'] == 'Ctrl-C':      # a lost scheduler has nothing left to cancel
            for fut in futures:
                fut.cancel()
    info['wall_s'] = time.perf_counter() - t0
    return info


def lost_scheduler(client, exc) -> str:
    """
    Return the reason of an interruption by a lost scheduler, naming its address.

    Parameters
    ----------
    client : distributed.Client
        The study's client.
    exc : Exception
        What the client raised: ``CancelledError`` (Dask cancels every future when the
        connection drops), ``CommClosedError`` (an ``OSError``) or ``TimeoutError``.

    Returns
    -------
    str
        E.g. ``lost the scheduler tcp://10.0.0.5:8786 (scheduler-connection-lost)``.

    """
    address = getattr(client.scheduler, 'address', None) or 'the scheduler'
    why = getattr(exc, 'reason', None) or f'{type(exc).__name__}: {exc}'
    return f'lost the scheduler {address} ({why})'


def finish(plan, out: Path, info: dict, spec_path, engine: str) -> list:
    """
    Write runs.parquet, runs.csv, study.json and report.md from the journal.

    Parameters
    ----------
    plan : Plan
        The study.
    out : pathlib.Path
        The study directory.
    info : dict
        ``execute``'s counts.
    spec_path : str
        Where the spec came from.
    engine : str
        The cluster used (for study.json).

    Returns
    -------
    list of dict
        The table's rows.

    """
    journal = read_journal(out / 'journal.jsonl')
    rows = table_rows(plan, journal)
    write_tables(plan, rows, out)
    keys = {r['key'] for r in plan.runs}
    workers = collections.Counter(journal[k].get('worker') for k in keys if k in journal)
    status = collections.Counter(r['status'] for r in rows)
    meta = {'name': plan.name, 'spec_file': str(spec_path), 'spec': plan.spec,
            'resolved': plan.ranges, 'columns': columns_of(plan), 'engine': engine,
            'versions': versions(), 'runs': len(plan.runs), 'rows': len(rows),
            'complete': len(rows) == len(plan.runs), 'status_counts': dict(status),
            'per_worker_runs': dict(workers), 'this_invocation': info,
            'simulated_s': plan.duration * len(rows),
            'run_cpu_s': sum(r['wall_s'] for r in rows)}
    tmp = out / 'study.json.tmp'
    tmp.write_text(json.dumps(meta, indent=2, default=str), encoding='utf-8')
    os.replace(tmp, out / 'study.json')
    from .study_report import write_report
    write_report(plan, rows, out, meta)
    return rows


def add_arguments(name, p):
    """Add ``rfnn study``'s arguments to its parser."""
    p.add_argument('spec', help='the study spec (YAML), e.g. config/studies/paper-claims.yaml; '
                                'a bare name picks a built-in study')
    p.add_argument('--out', type=Path, required=True,
                   help='study directory: runs.parquet, runs.csv, study.json, report.md')
    add_cluster_arguments(p, 'study')
    p.add_argument('--batch', type=int, default=None, metavar='RUNS',
                   help='runs per Dask task (default: automatic)')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')


def add_cluster_arguments(p, what: str):
    """
    Add --scheduler, --workers and --resume (of ``rfnn study`` and ``rfnn tune``).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    what : str
        What --resume continues ('study', 'tune').

    """
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help='tcp://HOST:PORT of a running Dask scheduler (default: a LocalCluster)')
    p.add_argument('--workers', type=int, default=os.cpu_count() or 1, metavar='N',
                   help='LocalCluster worker processes, one thread each (default: the cores)')
    p.add_argument('--resume', action='store_true',
                   help=f'continue the {what} in --out (rerunning into it does the same; '
                        '--resume also insists that there is one)')


def spec_file(arg: str, folder: str = 'studies') -> Path:
    """Return the spec's path: a file, or the name of a built-in one in config/``folder``/."""
    p = Path(arg)
    if p.is_file() or p.suffix:
        return p
    from ...core.params import default_config_dir
    return default_config_dir() / folder / f'{arg}.yaml'


def run(name, args) -> int:
    """Run ``rfnn study``; exit 2 for a bad spec or directory, 1 if runs are missing."""
    return _run_command('study', args, _load, 'journal.jsonl', _foreign, _run_locked)


def _load(args):
    if args.batch is not None and args.batch < 1:
        raise SpecError(f'--batch {args.batch}: must be at least 1')
    path = spec_file(args.spec)
    return path, resolve(load_spec(path))


def _run_command(tool: str, args, load, marker: str, foreign, body) -> int:
    """Check --workers, ``load(args)`` the (path, plan), check and lock --out, run ``body``."""
    def fail(msg):
        print(f'rfnn {tool}: {msg}', file=sys.stderr)
        return 2

    if args.workers < 1:
        return fail(f'--workers {args.workers}: must be at least 1')
    try:
        path, plan = load(args)
    except SpecError as exc:
        return fail(str(exc))
    out = Path(args.out)
    problem = _check_out(out, plan, args.resume, tool, marker, foreign)
    if problem:
        return fail(problem)
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock(out)
    if lock is None:
        return fail(f'{out} is in use by another rfnn {tool} (remove {out}/.lock if it is not)')
    try:
        return body(plan, out, args, path)
    finally:
        os.unlink(lock)


def _run_locked(plan, out, args, path) -> int:
    print(f'study {plan.name}: {len(plan.runs)} runs x {plan.duration:g} s', flush=True)
    try:
        client, cluster = connect(args.scheduler, args.workers)
    except (OSError, TimeoutError) as exc:
        print(f'rfnn study: cannot reach the scheduler {args.scheduler}: {exc}', file=sys.stderr)
        return 2
    engine = args.scheduler or f'LocalCluster({args.workers} workers x 1 thread)'
    try:
        info = execute(plan, out, client, args.batch, not args.no_progress)
    finally:
        _close(client, cluster)
    rows = finish(plan, out, info, path, engine)
    n_bad = sum(r['status'] != 'ok' for r in rows)
    print(f'{len(rows)} of {len(plan.runs)} runs in {out} ({info["ran"]} ran now in '
          f'{info["wall_s"]:.1f} s, {info["already_done"]} were done; {n_bad} diverged or '
          f'failed); report: {out / "report.md"}, page: {out / "report.html"}')
    if info['interrupted'] or len(rows) < len(plan.runs):
        print(f'rfnn study: incomplete ({info["interrupted"] or "runs lost"}): {len(rows)} of '
              f'{len(plan.runs)} runs are in {out}; rerun the same command (or add --resume, '
              f'on this or any cluster) to run the {len(plan.runs) - len(rows)} missing',
              file=sys.stderr)
        return 130 if info['interrupted'] == 'Ctrl-C' else 1
    return 0


def _close(client, cluster):
    import logging
    quiet = logging.getLogger('distributed.client')   # its reconnect loop logs a traceback
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        client.close(timeout=10)
    except (OSError, TimeoutError):
        pass
    finally:
        quiet.setLevel(level)
    if cluster is not None:
        cluster.close(timeout=20)


def _check_out(out: Path, plan, resume: bool, tool: str, marker: str, foreign):
    """Return why --out cannot hold ``plan`` (``foreign(out, plan, DIR/<tool>.json)``), or None."""
    if out.exists() and not out.is_dir():
        return f'--out {out}: not a directory'
    meta = out / f'{tool}.json'
    if resume and not (out / marker).exists():
        return f'--resume: {out} holds no {tool} to resume'
    if meta.exists():
        try:
            return foreign(out, plan, json.loads(meta.read_text(encoding='utf-8')))
        except json.JSONDecodeError:
            return None
    if out.is_dir() and any(out.iterdir()) and not (out / marker).exists():
        return f'--out {out} is not empty and holds no {tool}; choose another --out'
    return None


def _foreign(out: Path, plan, meta: dict):
    other = meta.get('name')
    if other and other != plan.name:
        return f'--out {out} holds study {other!r}, not {plan.name!r}; choose another --out'
    return None


def _lock(out: Path):
    lock = out / '.lock'
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        try:
            pid = int(lock.read_text() or 0)
            os.kill(pid, 0)
            return None
        except (ValueError, ProcessLookupError):    # a stale lock of a dead study
            os.unlink(lock)
            return _lock(out)
        except PermissionError:
            return None
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    return lock
