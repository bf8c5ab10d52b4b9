"""
``make mutation``: cosmic-ray over the modules of mutation/plan.py, each against its tests.

Every lane (``--jobs``) works in its own copy of the tree under ``--out`` (the checkout is
never mutated): per module, a baseline run of its tests (they must pass unmutated; the
per-mutant timeout is a multiple of it), then ``cosmic-ray init``, the operator filter,
``cosmic-ray exec``. The report (``--out``/report.md, summary.json) gives the score per
module and every survivor with its diff, marked equivalent when plan.EQUIVALENT says so;
the end of the output is a per-module table (killed, survived, equivalent, not run, score =
killed / (run - equivalent), verdict) and each live survivor. Exit 1 if a module is below
``TARGET`` (a survivor not a known equivalent), has mutants not run, or its tests fail
unmutated.

Usage: python mutation/run.py [--jobs N] [--only PATH ...] [--out DIR]
"""
import argparse
import hashlib
import json
import os
from pathlib import Path
import queue
import shutil
import subprocess
import sys
import threading
import time

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
import plan  # noqa: E402

BIN = Path(sys.executable).parent
TIMEOUT_FACTOR, TIMEOUT_MIN = 3.0, 30.0
TARGET = 1.0        # share of the non-equivalent mutants a module's tests must kill (issue 19)
RESUME = False      # --resume: keep the sessions of unchanged modules, re-test their survivors
#                     and run what is pending


def copy_tree(dest: Path):
    """Copy the checkout's files (tracked and new, not ignored) to ``dest``."""
    files = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '-z'], cwd=ROOT,
                           capture_output=True, check=True).stdout.decode().split('\0')
    if dest.exists():
        shutil.rmtree(dest)
    for f in filter(None, files):
        src = ROOT / f
        if src.is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / f)


PLUGINS = ['-p', 'hypothesis.extra.pytestplugin', '-p', 'pytest_timeout',
           '-p', 'hypothesis_mutation']


def environment(tree: Path, target) -> list:
    """Return the ``env`` assignments of a module's test runs in ``tree``."""
    env = [f'PYTHONPATH={tree}:{HERE}', 'HYPOTHESIS_PROFILE=mutation', 'PYTHONHASHSEED=0',
           'PYTEST_DISABLE_PLUGIN_AUTOLOAD=1']
    return env + (['NUMBA_DISABLE_JIT=1'] if target.nojit else [])


def coverage_map(tree: Path, module: str, target, out: Path, log):
    """
    Run the module's tests once, unmutated, recording which test executes which line.

    Returns
    -------
    tuple
        (path of the map, seconds the run took) or (None, seconds) if a test fails.

    """
    name = module.replace('/', '.')
    env = environment(tree, target)
    base = ['env', *env, sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
            *PLUGINS]
    listed = subprocess.run(base + ['--co', *target.tests], cwd=tree, capture_output=True,
                            text=True)
    order = [x for x in listed.stdout.splitlines() if '::' in x]
    data = out / f'{name}.coverage'
    t0 = time.monotonic()
    run = subprocess.run(['env', f'COVERAGE_FILE={data}', *base[1:], '-p', 'pytest_cov',
                          f'--cov={tree / "rfnn_control"}', '--cov-context=test',
                          '--cov-report=', *target.tests], cwd=tree, capture_output=True,
                         text=True)
    seconds = time.monotonic() - t0
    if run.returncode != 0 or not order:
        log(f'{module}: its tests fail unmutated:\n{run.stdout[-3000:]}{listed.stdout[-500:]}')
        return None, seconds
    import coverage
    cov = coverage.Coverage(data_file=str(data))
    cov.load()
    path = str((tree / module).resolve())
    statements = cov.analysis2(path)[1]
    tests, imported = {}, []
    for line, contexts in cov.get_data().contexts_by_lineno(path).items():
        ids = sorted({c.rsplit('|', 1)[0] for c in contexts if c})
        if ids:
            tests[str(line)] = ids
        if '' in contexts:
            imported.append(line)
    cmap = out / f'{name}.lines.json'
    cmap.write_text(json.dumps({'statements': statements, 'tests': tests, 'imported': imported,
                                'order': order, 'paths': list(target.tests)}),
                    encoding='utf-8')
    return cmap, seconds


def test_command(tree: Path, module: str, target, cmap: Path, pristine: Path, timeout,
                 sock: Path) -> list:
    """Return the per-mutant command (run in ``tree``): the covering tests, -x, forked."""
    return ['env', *environment(tree, target), f'MUTATION_FORKSERVER={sock}', sys.executable,
            str(HERE / 'select_tests.py'),
            str(cmap), module, str(pristine), '--', '-x', '-q', '-p', 'no:cacheprovider',
            *PLUGINS, f'--timeout={int(timeout)}']


def toml_list(items) -> str:
    """Return a TOML array of strings (literal strings: regexes keep their backslashes)."""
    return '[' + ', '.join(f"'{i}'" for i in items) + ']'


def run_module(tree: Path, module: str, target, out: Path, log) -> dict:
    """Map, init, filter and exec one module in ``tree``; return its counts."""
    name = module.replace('/', '.')
    t0 = time.monotonic()
    cmap, baseline = coverage_map(tree, module, target, out, log)
    if cmap is None:
        return {'module': module, 'error': 'tests fail unmutated', 'baseline_s': baseline}
    pristine = out / f'{name}.pristine'
    shutil.copy2(tree / module, pristine)
    timeout = max(TIMEOUT_MIN, TIMEOUT_FACTOR * baseline)
    sock = out / f'{name}.sock'
    server = subprocess.Popen(['env', *environment(tree, target), sys.executable,
                               str(HERE / 'forkserver.py'), str(sock)], cwd=tree,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while not sock.exists() and server.poll() is None:
            time.sleep(0.1)
        res = _session(tree, module, target, out, cmap, pristine, timeout, sock)
    finally:
        server.kill()
        server.wait()
    res.update(baseline_s=round(baseline, 1), wall_s=round(time.monotonic() - t0, 1))
    log(f'{module}: {res["killed"]}/{res["mutants"]} killed, {len(res["survivors"])} '
        f'survived, {res["wall_s"]:.0f} s')
    return res


def _session(tree, module, target, out, cmap, pristine, timeout, sock) -> dict:
    """Init, filter and exec the cosmic-ray session of one module; return its counts."""
    name = module.replace('/', '.')
    cmd = ' '.join(test_command(tree, module, target, cmap, pristine, timeout, sock))
    cfg = tree / f'{name}.toml'
    cfg.write_text(
        '[cosmic-ray]\n'
        f'module-path = "{module}"\n'
        f'timeout = {timeout + 30.0}\n'
        'excluded-modules = []\n'
        f"test-command = '{cmd}'\n"
        '[cosmic-ray.distributor]\nname = "local"\n'
        '[cosmic-ray.filters.operators-filter]\n'
        f'exclude-operators = {toml_list(plan.EXCLUDE_OPERATORS)}\n', encoding='utf-8')
    db = out / f'{name}.sqlite'
    stamp = out / f'{name}.sha256'      # the source a session's mutants were numbered in
    digest = hashlib.sha256((tree / module).read_bytes()).hexdigest()
    steps = [['cosmic-ray', 'exec', str(cfg), str(db)]]
    if RESUME and db.exists() and stamp.exists() and stamp.read_text() == digest:
        retest_survivors(db)
    else:                               # cosmic-ray numbers mutants by occurrence: a changed
        if db.exists():                 # source needs a new session
            db.unlink()
        stamp.write_text(digest)
        steps[:0] = [['cosmic-ray', 'init', str(cfg), str(db)],
                     ['cr-filter-operators', str(db), str(cfg)],
                     ['cr-filter-pragma', str(db)]]
    for step in steps:
        if step[1] == 'exec':
            one_number_mutant(db)
        subprocess.run([str(BIN / step[0]), *step[1:]], cwd=tree, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    dump = subprocess.run([str(BIN / 'cosmic-ray'), 'dump', str(db)], cwd=tree,
                          capture_output=True, text=True, check=True).stdout
    return summarize(module, dump)


def one_number_mutant(db: Path):
    """
    Skip the second of NumberReplacer's two mutants of a literal (n - 1 after n + 1).

    Both ask whether the tests pin the number; one answer is enough, and numbers are
    half of all mutants here.
    """
    from cosmic_ray.work_db import use_db, WorkDB
    from cosmic_ray.work_item import WorkerOutcome, WorkResult
    with use_db(str(db), WorkDB.Mode.open) as wdb:
        items = sorted((i for i in wdb.pending_work_items
                        if i.mutations[0].operator_name == 'core/NumberReplacer'),
                       key=lambda i: i.mutations[0].occurrence)
        seen, skip = set(), []
        for item in items:
            pos = tuple(item.mutations[0].start_pos)
            (skip.append(item.job_id) if pos in seen else seen.add(pos))
        if skip:
            wdb.set_multiple_results(skip, WorkResult(output='the literal\'s other offset',
                                                      worker_outcome=WorkerOutcome.SKIPPED))


def retest_survivors(db: Path):
    """Forget the survivors' results (``--resume``): the current tests judge them again."""
    from cosmic_ray.work_db import use_db, WorkDB, WorkResultStorage
    from cosmic_ray.work_item import TestOutcome
    with use_db(str(db), WorkDB.Mode.open) as wdb:
        with wdb._session_maker.begin() as session:
            session.query(WorkResultStorage).filter(
                WorkResultStorage.test_outcome == TestOutcome.SURVIVED).delete()


def summarize(module: str, dump: str) -> dict:
    """Count a session's outcomes; list survivors with line, operator, diff, verdict."""
    lines = (ROOT / module).read_text(encoding='utf-8').splitlines()
    counts = {'module': module, 'mutants': 0, 'killed': 0, 'skipped': 0, 'incompetent': 0,
              'pending': 0, 'survivors': []}
    for row in filter(None, dump.splitlines()):
        item, result = json.loads(row)
        if result is None:
            counts['pending'] += 1          # exec stopped before it (see the lane's log)
            continue
        if result.get('worker_outcome') == 'skipped':
            counts['skipped'] += 1
            continue
        counts['mutants'] += 1
        outcome = result.get('test_outcome')
        if outcome == 'killed':
            counts['killed'] += 1
        elif outcome == 'incompetent':
            counts['incompetent'] += 1      # the mutant does not run at all: as good as killed
            counts['killed'] += 1
        else:
            m = item['mutations'][0]
            line = m['start_pos'][0]
            diff = result.get('diff') or ''
            text = next((x[1:].strip() for x in diff.splitlines()
                         if x.startswith('+') and not x.startswith('+++')), '')
            where = f"{m.get('definition_name')}: {text}"     # 'function: mutated line'
            why = next((e[3] for e in plan.EQUIVALENT
                        if e[0] in (module, '*') and e[1] == m['operator_name']
                        and e[2] in where), None)
            uncovered = 'no test executes the mutated statement' in (result.get('output') or '')
            counts['survivors'].append({'line': line, 'operator': m['operator_name'],
                                        'occurrence': m['occurrence'], 'mutant': text,
                                        'source': lines[line - 1].strip(), 'diff': diff,
                                        'equivalent': why,
                                        'uncovered': uncovered})
    return counts


def score_of(r: dict) -> dict:
    """
    Return a module's figures: mutants, killed, survived, equivalents, live, pending, score.

    The score is the share of the non-equivalent mutants run that the tests killed.
    """
    if 'error' in r:
        return {'module': r['module'], 'error': r['error']}
    eq = sum(s['equivalent'] is not None for s in r['survivors'])
    live = len(r['survivors']) - eq
    judged = r['mutants'] - eq
    return {'module': r['module'], 'mutants': r['mutants'], 'killed': r['killed'],
            'survived': len(r['survivors']), 'equivalent': eq, 'live': live,
            'pending': r.get('pending', 0),
            'score': r['killed'] / judged if judged else 1.0}


def report(results: list, out: Path, wall: float, jobs: int):
    """Write report.md and summary.json; return the modules' figures (``score_of``)."""
    scores = [score_of(r) for r in results]
    md = [f'# Mutation testing ({time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, '
          f'{jobs} lane(s), {wall:.0f} s wall)', '',
          f'Score: killed / (run - equivalent); target {100 * TARGET:.0f} % with nothing '
          'left not run.', '',
          '| module | mutants | killed | survived | equivalent | not run | score | wall (s) |',
          '| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |']
    for r, sc in zip(results, scores):
        if 'error' in sc:
            md.append(f'| {r["module"]} | {r["error"]} | | | | | | |')
            continue
        md.append(f'| {r["module"]} | {r["mutants"]} | {r["killed"]} | {len(r["survivors"])} '
                  f'| {sc["equivalent"]} | {sc["pending"]} | {100 * sc["score"]:.1f} % '
                  f'| {r["wall_s"]:.0f} |')
    for r in results:
        for s in r.get('survivors', []):
            verdict = (f'equivalent: {s["equivalent"]}' if s['equivalent'] else
                       'SURVIVED, not covered' if s['uncovered'] else 'SURVIVED')
            md += ['', f'## {r["module"]}:{s["line"]} {s["operator"]} ({verdict})', '',
                   '```diff', s['diff'].strip(), '```']
    (out / 'report.md').write_text('\n'.join(md) + '\n', encoding='utf-8')
    (out / 'summary.json').write_text(json.dumps(results, indent=1), encoding='utf-8')
    return scores


def print_summary(results: list, scores: list, out: Path) -> int:
    """
    Print the per-module summary table and every live survivor; return the exit status.

    Returns
    -------
    int
        1 if a module is below ``TARGET``, has mutants not run (its score is then
        unknown) or its tests failed unmutated; else 0.

    """
    if not scores:
        print(f'no mutation sessions in {out}')
        return 1
    width = max(len(sc['module']) for sc in scores)
    print(f'\n{"module":<{width}}  killed  survived  equivalent  not run    score  verdict')
    below = 0
    for sc in scores:
        if 'error' in sc:
            below += 1
            print(f'{sc["module"]:<{width}}  ERROR: {sc["error"]}')
            continue
        short = sc['score'] < TARGET or sc['pending']
        below += bool(short)
        verdict = ('below target' if sc['score'] < TARGET else
                   'incomplete' if sc['pending'] else 'ok')
        print(f'{sc["module"]:<{width}}  {sc["killed"]:6d}  {sc["survived"]:8d}  '
              f'{sc["equivalent"]:10d}  {sc["pending"]:7d}  {100 * sc["score"]:5.1f} %  {verdict}')
    for r in results:
        for s in r.get('survivors', []):
            if s['equivalent'] is None:
                print(f'  SURVIVED{" (not covered)" if s["uncovered"] else ""} '
                      f'{r["module"]}:{s["line"]} {s["operator"]}: {s["mutant"]}')
    live = sum(sc.get('live', 0) for sc in scores)
    print(f'target {100 * TARGET:.0f} % of the non-equivalent mutants killed; {below} of '
          f'{len(scores)} module(s) short of it; {live} survivor(s) not known equivalent; '
          f'report: {out / "report.md"}')
    return 1 if below else 0


def main(argv=None) -> int:
    """Run the mutation session; return 1 if a non-equivalent mutant survived."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--jobs', type=int, default=max(1, (os.cpu_count() or 2) // 2))
    p.add_argument('--only', nargs='*', default=None, help='module paths of plan.MODULES')
    p.add_argument('--out', type=Path, default=ROOT / 'build' / 'mutation')
    p.add_argument('--report', action='store_true',
                   help='only write the report of the sessions in --out (nothing runs)')
    p.add_argument('--resume', action='store_true',
                   help='keep the sessions in --out: re-test their survivors with the current '
                        'tests and run the mutants not yet run')
    args = p.parse_args(argv)
    global RESUME
    RESUME = args.resume
    args.out = args.out.resolve()        # the lanes run in their trees
    modules = [m for m in plan.MODULES if args.only is None or m in args.only]
    unknown = set(args.only or ()) - set(plan.MODULES)
    if unknown:
        p.error(f'--only {sorted(unknown)}: not in mutation/plan.py; known: {list(plan.MODULES)}')
    args.out.mkdir(parents=True, exist_ok=True)
    work, results, lock = queue.Queue(), [], threading.Lock()
    for m in modules:
        work.put(m)

    def log(text):
        with lock:
            print(text, flush=True)

    def lane(i):
        tree = args.out / f'tree{i}'
        copy_tree(tree)
        while True:
            try:
                m = work.get_nowait()
            except queue.Empty:
                return
            try:
                r = run_module(tree, m, plan.MODULES[m], args.out, log)
            except (OSError, subprocess.CalledProcessError) as exc:
                log(f'{m}: {exc}')
                r = {'module': m, 'error': str(exc)}
            with lock:
                results.append(r)

    if args.report:
        results = []
        for m in modules:
            db = args.out / f'{m.replace("/", ".")}.sqlite'
            if db.exists():
                dump = subprocess.run([str(BIN / 'cosmic-ray'), 'dump', str(db)],
                                      capture_output=True, text=True, check=True).stdout
                results.append(dict(summarize(m, dump), wall_s=float('nan')))
        return print_summary(results, report(results, args.out, float('nan'), args.jobs),
                             args.out)
    t0 = time.monotonic()
    threads = [threading.Thread(target=lane, args=(i,)) for i in range(min(args.jobs,
                                                                           len(modules)))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    results.sort(key=lambda r: modules.index(r['module']))
    return print_summary(results, report(results, args.out, time.monotonic() - t0, args.jobs),
                         args.out)


if __name__ == '__main__':
    sys.exit(main())
