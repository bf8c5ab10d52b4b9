"""
``rfnn study``: a small study on a LocalCluster and on an external Dask cluster.

The external cluster is a ``dask scheduler`` and two ``dask worker`` processes
on 127.0.0.1; one worker is killed mid-study and the study is interrupted
(SIGINT), then resumed. In another study the scheduler is SIGKILLed mid-study:
the command must end promptly, naming the scheduler and --resume, with
consistent tables, and resume on a LocalCluster. The tables must be complete,
without duplicates and equal to the LocalCluster's to the bit; rows must equal
direct simulate() calls; the compiled metrics-only loop must equal the logged
path.
"""
import csv
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from cluster_support import ctrl_c_default, free_port, wait_lines
import numpy as np
import pyarrow.parquet as pq
import pytest

from rfnn_control.core import fast
from rfnn_control.core.params import load_config
from rfnn_control.core.simulation import simulate
from rfnn_control.tools.cli import main
from rfnn_control.tools.study.study import METRICS, read_journal
import study_gate

ROOT = Path(__file__).resolve().parent.parent
VENV_BIN = Path(sys.executable).parent
SPEC = """
name: small
duration: {duration}
cases: [I]
controllers: [RFNN_WDFO, PID_FF]
grid:
  controller_node.Lambda1: [[300.0, 300.0], [500.0, 500.0]]
monte_carlo:
  n: {n}
  seed: 7
  parameters:
    plant_node.sigma0: {{uniform: [0.7, 1.3], relative: true}}
    plant_node.deadzone_plus: {{normal: [1.0, 0.2], relative: true, truncate: [0.5, 1.5]}}
    plant_node.m2: {{uniform: [0.0, 1.0], add: true}}
seeds: [1, 2]
report:
  - {{kind: ecdf, metric: rms_2}}
  - {{kind: win_rate, metric: rms_2}}
  - {{kind: divergence}}
  - {{kind: sweep, x: controller_node.Lambda1, metric: rms_1}}
"""
COLUMNS = ['case', 'controller', 'controller_node.Lambda1', 'plant_node.sigma0',
           'plant_node.deadzone_plus', 'plant_node.m2', 'draw', 'seed', *METRICS,
           'chatter', 'diverged', 'status', 'error', 'wall_s', 'key']


def _spec(tmp_path, duration=0.2, n=3):
    p = tmp_path / 'small.yaml'
    p.write_text(SPEC.format(duration=duration, n=n), encoding='utf-8')
    return p


def _table(out):
    t = pq.read_table(out / 'runs.parquet')
    return t.column_names, t.to_pylist()


def _overrides(row):
    ov = {}
    for c in COLUMNS:
        if '.' in c:
            node, name = c.split('.')
            ov.setdefault(node, {})[name] = row[c]
    ov.setdefault('controller_node', {})['seed'] = row['seed']
    return ov


@pytest.fixture(scope='module')
def local_study(tmp_path_factory):
    """Run the small study (2 s runs) on a 2-worker LocalCluster, once for the module."""
    tmp = tmp_path_factory.mktemp('local')
    spec, out = _spec(tmp, duration=2.0, n=4), tmp / 'out'
    rc = main(['study', str(spec), '--out', str(out), '--workers', '2', '--no-progress'])
    assert rc == 0
    return spec, out


def _assert_same_metrics(out, other):
    """Assert two study directories hold the same rows: metrics, key and status to the bit."""
    _, rows = _table(out)
    _, theirs = _table(other)
    assert [{k: r[k] for k in METRICS + ('key', 'status')} for r in rows] == \
        [{k: r[k] for k in METRICS + ('key', 'status')} for r in theirs]


def test_local_cluster_table(local_study):
    spec, out = local_study
    cols, rows = _table(out)
    assert cols == COLUMNS
    assert len(rows) == 1 * 2 * 2 * 4 * 2
    assert len({r['key'] for r in rows}) == len(rows)
    assert all(r['status'] == 'ok' and r['error'] == '' for r in rows), rows
    meta = json.loads((out / 'study.json').read_text())
    assert meta['complete'] and sum(meta['per_worker_runs'].values()) == len(rows)
    assert len(meta['per_worker_runs']) == 2
    assert meta['versions']['dask'] and meta['resolved']['monte_carlo']['plant_node.sigma0']
    report = (out / 'report.md').read_text()
    assert 'ECDF' in report and 'win rate' in report and '.png' in report
    for line in report.splitlines():
        if line.startswith('!['):
            assert (out / line.split('(')[-1].rstrip(')')).is_file()
    # paired draws: both controllers and both grid points see the same plant
    by_draw = {}
    for r in rows:
        by_draw.setdefault(r['draw'], set()).add(json.dumps(r['plant_node.sigma0']))
    assert all(len(v) == 1 for v in by_draw.values()) and len(by_draw) == 4
    # relative draws are stored multiplied out, additive ones added
    defaults = load_config()
    assert all(0.7 * d <= v <= 1.3 * d for r in rows
               for v, d in zip(r['plant_node.sigma0'], defaults['plant_node']['sigma0']))
    assert all(0.75 <= r['plant_node.m2'] <= 1.75 for r in rows)
    csv_lines = (out / 'runs.csv').read_text().splitlines()
    assert csv_lines[0].split(',') == COLUMNS and len(csv_lines) == len(rows) + 1


def test_rows_equal_direct_simulate(local_study):
    _, out = local_study
    _, rows = _table(out)
    for r in rows[::5]:      # both controllers (compiled and logged path), several draws
        m = fast.metrics_of(simulate(r['case'], r['controller'], 2.0, overrides=_overrides(r)))
        for k in METRICS:
            assert r[k] == m[k] or (np.isnan(r[k]) and np.isnan(m[k])), (k, r, m)
        assert r['diverged'] == m['diverged']


def test_resume_runs_nothing_twice(local_study, tmp_path):
    spec, out = local_study
    copy = tmp_path / 'out'
    copy.mkdir()
    lines = (out / 'journal.jsonl').read_text().splitlines()
    # an interrupted study: 5 runs missing and a torn last line
    (copy / 'journal.jsonl').write_text('\n'.join(lines[:-5]) + '\n' + lines[-5][:30])
    assert main(['study', str(spec), '--out', str(copy), '--resume', '--workers', '2',
                 '--no-progress']) == 0
    journal = (copy / 'journal.jsonl').read_text().splitlines()
    keys = [json.loads(x)['key'] for x in journal]
    assert len(keys) == len(lines) and len(set(keys)) == len(keys)
    assert main(['study', str(spec), '--out', str(copy), '--workers', '1',
                 '--no-progress']) == 0
    assert (copy / 'journal.jsonl').read_text().splitlines() == journal   # nothing ran
    _, a = _table(copy)
    _, b = _table(out)
    assert [{k: r[k] for k in METRICS + ('key',)} for r in a] == \
        [{k: r[k] for k in METRICS + ('key',)} for r in b]


def _gated_workers(start, address, gate, n):
    """Start ``n`` one-thread workers whose tasks pass study_gate's gate in ``gate``."""
    gate.mkdir()
    env = {**os.environ, 'PYTHONPATH': str(ROOT), 'STUDY_GATE': str(gate)}
    return [start(str(VENV_BIN / 'dask'), 'worker', address, '--nthreads', '1', '--no-nanny',
                  '--no-dashboard', '--host', '127.0.0.1', '--preload',
                  str(ROOT / 'test' / 'study_gate.py'), env=env) for _ in range(n)]


def _wait_waiting(gate, at_least, pids, proc, timeout=90):
    """Wait until every worker of ``pids`` waits at the gate with a ticket >= ``at_least``."""
    end = time.monotonic() + timeout
    while not set(pids) <= study_gate.waiting(gate, at_least):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, f'workers {pids} never reached ticket {at_least}'
        time.sleep(0.005)


def test_scheduler_killed_worker_interrupt_resume(local_study, tmp_path):
    spec, local_out = local_study
    port = free_port()
    address = f'tcp://127.0.0.1:{port}'
    env = {**os.environ, 'PYTHONPATH': str(ROOT)}
    procs = []

    def start(*cmd, env=env):
        procs.append(subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        return procs[-1]

    try:
        start(str(VENV_BIN / 'dask'), 'scheduler', '--host', '127.0.0.1', '--port', str(port),
              '--no-dashboard')
        gate = tmp_path / 'gate'
        workers = _gated_workers(start, address, gate, 2)
        study_gate.set_limit(gate, 10)                # 10 runs (one a task), then both wait
        out = tmp_path / 'out'
        cmd = [sys.executable, '-m', 'rfnn_control.tools.cli', 'study', str(spec), '--out',
               str(out), '--scheduler', address, '--batch', '1', '--no-progress']
        _wait_workers(address, 2)
        study = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, preexec_fn=ctrl_c_default)
        procs.append(study)
        journal = out / 'journal.jsonl'
        _wait_waiting(gate, 10, [w.pid for w in workers], study)
        wait_lines(journal, 10, study)
        workers[0].kill()                         # a worker dies mid-study, mid-task
        workers[0].wait()
        study_gate.set_limit(gate, 20)            # the survivor goes on: 9 runs, then waits
        _wait_waiting(gate, 20, [workers[1].pid], study)
        wait_lines(journal, 19, study)
        study.send_signal(signal.SIGINT)          # then Ctrl-C, 13 runs short
        _, err = study.communicate(timeout=60)
        assert study.returncode == 130, err
        assert 'incomplete' in err
        cols, rows = _table(out)
        done = read_journal(journal)
        assert cols == COLUMNS and len(rows) == 19
        assert {r['key'] for r in rows} == set(done) and len(done) == len(rows)
        before = journal.read_text().splitlines()
        # resume on the surviving worker: runs only what is missing
        study_gate.set_limit(gate, 10**6)
        cmd.append('--resume')
        res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        after = journal.read_text().splitlines()
        keys = [json.loads(x)['key'] for x in after]
        assert after[:19] == before and len(keys) == len(set(keys)) == 32
        _assert_same_metrics(out, local_out)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)


def test_scheduler_lost_mid_study_then_resume_on_local_cluster(local_study, tmp_path):
    spec, clean = local_study
    port = free_port()
    address = f'tcp://127.0.0.1:{port}'
    env = {**os.environ, 'PYTHONPATH': str(ROOT)}
    procs = []

    def start(*cmd, env=env, **kw):
        kw.setdefault('stdout', subprocess.DEVNULL)
        kw.setdefault('stderr', subprocess.DEVNULL)
        procs.append(subprocess.Popen(cmd, cwd=ROOT, env=env, **kw))
        return procs[-1]

    try:
        scheduler = start(str(VENV_BIN / 'dask'), 'scheduler', '--host', '127.0.0.1',
                          '--port', str(port), '--no-dashboard')
        gate = tmp_path / 'gate'
        worker, = _gated_workers(start, address, gate, 1)
        study_gate.set_limit(gate, 3)                 # 3 runs, then the 4th waits in its task
        _wait_workers(address, 1)
        out = tmp_path / 'out'
        study = start(sys.executable, '-m', 'rfnn_control.tools.cli', 'study', str(spec),
                      '--out', str(out), '--scheduler', address, '--batch', '1',
                      '--no-progress', stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                      text=True)
        journal = out / 'journal.jsonl'
        _wait_waiting(gate, 3, [worker.pid], study)
        wait_lines(journal, 3, study)
        scheduler.kill()                          # SIGKILL: no goodbye to the client
        try:
            _, err = study.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            raise AssertionError('rfnn study hangs after losing its scheduler')
        assert study.returncode == 1, err
        assert f'lost the scheduler {address}' in err and '--resume' in err, err
        assert 'Traceback' not in err, err
        before = journal.read_text().splitlines()
        _consistent(out, 3, 4)
        assert not json.loads((out / 'study.json').read_text())['complete']
        # resume on a LocalCluster: only the missing runs, equal to the clean study
        assert main(['study', str(spec), '--out', str(out), '--resume', '--workers', '2',
                     '--no-progress']) == 0
        after = journal.read_text().splitlines()
        assert after[:len(before)] == before
        keys = [json.loads(x)['key'] for x in after]
        assert len(keys) == len(set(keys)) == 32
        _consistent(out, 32, 33)
        _assert_same_metrics(out, clean)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.kill()
            p.communicate(timeout=30)


def _consistent(out, lo, hi):
    """Check runs.parquet and runs.csv: lo <= rows < hi, unique keys, complete, = journal."""
    cols, rows = _table(out)
    done = read_journal(out / 'journal.jsonl')
    assert cols == COLUMNS and lo <= len(rows) < hi
    assert len({r['key'] for r in rows}) == len(rows) == len(done)
    for r in rows:
        assert all(r[c] is not None for c in COLUMNS) and r['status'] in ('ok', 'diverged'), r
        assert all(r[c] == done[r['key']][c] for c in COLUMNS), (r, done[r['key']])
    with open(out / 'runs.csv', newline='', encoding='utf-8') as f:
        table = list(csv.DictReader(f))
    assert [r['key'] for r in table] == [r['key'] for r in rows]
    assert all(float(a['rms_2']) == b['rms_2'] for a, b in zip(table, rows))


def _wait_workers(address, n, timeout=60):
    from distributed import Client
    with Client(address, timeout='30s') as c:
        c.wait_for_workers(n, timeout=timeout)


@pytest.mark.parametrize('mutate, words', [
    (lambda s: s.replace('controller_node.Lambda1:', 'controller_node.Lambda9:'),
     ['controller_node.Lambda9', "no parameter 'Lambda9'"]),
    (lambda s: s.replace('[[300.0, 300.0], [500.0, 500.0]]', '[[300.0, -5.0]]'),
     ['controller_node.Lambda1', '-5.0']),
    (lambda s: s.replace(', truncate: [0.5, 1.5]', ''),
     ['plant_node.deadzone_plus', 'normal [1.0, 0.2]', 'unbounded']),
    (lambda s: s.replace('uniform: [0.7, 1.3]', 'uniform: [-0.5, 1.3]'),
     ['plant_node.sigma0', '-387.5']),
    (lambda s: s.replace('PID_FF', 'NOPE'), ['controllers', 'NOPE']),
    (lambda s: s.replace('seeds:', 'sedes:'), ['unknown key', 'sedes']),
])
def test_bad_specs_refused_before_any_run(tmp_path, capsys, mutate, words):
    p = tmp_path / 'bad.yaml'
    p.write_text(mutate(SPEC.format(duration=0.2, n=3)), encoding='utf-8')
    assert main(['study', str(p), '--out', str(tmp_path / 'out'), '--no-progress']) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err
    assert 'Traceback' not in err and not (tmp_path / 'out').exists()


def test_cross_field_rule_refused(tmp_path, capsys):
    spec = SPEC.format(duration=0.2, n=3).replace(
        'plant_node.m2: {uniform: [0.0, 1.0], add: true}',
        'plant_node.Ts: {uniform: [0.5, 0.6], relative: true}')
    p = tmp_path / 'bad.yaml'
    p.write_text(spec, encoding='utf-8')
    assert main(['study', str(p), '--out', str(tmp_path / 'out'), '--no-progress']) == 2
    err = capsys.readouterr().err
    assert "'Tc'" in err and 'Ts' in err and 'draw 0' in err, err


@pytest.mark.parametrize('case', ['I', 'II', 'III_i', 'III_ii'])
def test_compiled_loop_equals_logged_path(case):
    variants = [{}, {'controller_node': {'friction_adaptation': 'oracle'}},
                {'controller_node': {'deadzone_selector': 'effort', 'precomp_smoothing': 2.0}},
                {'trajectory_node': {'reference': 'line'}, 'plant_node': {'substeps': 3}}]
    for controller in ('PD', 'RFNN', 'RFNN_WFO', 'RFNN_WDO', 'RFNN_WDFO'):
        for extra in variants if controller == 'RFNN_WDFO' else variants[:1]:
            ov = {k: dict(v) for k, v in extra.items()}
            ov.setdefault('controller_node', {})['controller'] = controller
            ov.setdefault('plant_node', {})['case'] = case
            cfg = load_config(overrides=ov)
            assert fast.unsupported(cfg, load_config()) is None
            a = fast.run_metrics(cfg, 1.2, case)
            b = fast.metrics_of(simulate(case, controller, 1.2, overrides=ov))
            assert a == b or all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a), \
                (controller, extra, a, b)


def test_compiled_loop_diverges_as_logged():
    ov = {'controller_node': {'controller': 'RFNN_WDFO', 'Lambda1': [5000.0, 5000.0],
                              'Lambda2': [5000.0, 5000.0]}}
    cfg = load_config(overrides=ov)
    a = fast.run_metrics(cfg, 1.0)
    b = fast.metrics_of(simulate('I', 'RFNN_WDFO', 1.0, overrides=ov))
    assert a['diverged'] and b['diverged'] and a['steps'] == b['steps'] < 1001
    assert all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def test_unsupported_goes_the_logged_way():
    d = load_config()
    cfg = load_config(overrides={'controller_node': {'delay_compensation': 'fixed'}})
    assert 'delay_compensation' in fast.unsupported(cfg, d)
    cfg = load_config(overrides={'plant_node': {'command_delay_steps': 2},
                                 'controller_node': {'controller': 'CT_LuGre'}})
    assert fast.unsupported(cfg, d) is None   # baselines and conditions compiled: test_fast.py
