"""
``rfnn tune SPEC.yaml --out DIR``: every controller tuned by Optuna on the same budget.

Optuna's ask-and-tell interface drives the search from this process, which alone writes
DIR/optuna.db; a trial's runs are study runs (tools/study) on the Dask cluster, asked and
told in rounds so that every controller gets the same number of trials. The rounds, the
resume and the held-out study (DIR/heldout/): docs/tuning.md ("How it runs").
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
import statistics
import sys
import time
import zlib

import numpy as np

from . import tune_spec
from .tune_spec import SpecError
from ..study import study as engine
from ..study.study_spec import Plan

RETRIES = 2            # rounds a trial with lost runs is retried before it is told FAIL


def make_sampler(kind: str, seed: int):
    """
    Return the Optuna sampler of a tune, seeded.

    Parameters
    ----------
    kind : str
        'tpe' (TPESampler) or 'cmaes' (CmaEsSampler).
    seed : int
        Its seed.

    Returns
    -------
    optuna.samplers.BaseSampler

    """
    import optuna
    if kind == 'cmaes':
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    return optuna.samplers.TPESampler(seed=seed)


def trial_seed(seed: int, name: str, number: int) -> int:
    """Return the sampler seed of a study's trial ``number``: a resumed tune asks the same."""
    return (seed * 1_000_003 + zlib.crc32(name.encode()) + number) % 2 ** 32


def storage_url(out: Path) -> str:
    """Return the SQLite URL of DIR/optuna.db (``optuna.load_study(storage=...)``)."""
    return f'sqlite:///{Path(out).resolve() / "optuna.db"}'


def distributions(space) -> dict:
    """Return Optuna's distributions of a search space (name -> Float/CategoricalDistribution)."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution
    return {p.name: (CategoricalDistribution(p.choices) if getattr(p, 'choices', None)
                     else FloatDistribution(p.low, p.high, log=p.log)) for p in space}


def run_value(row: dict, objective: dict) -> float:
    """
    Return one training run's contribution to the objective.

    Parameters
    ----------
    row : dict
        A study row.
    objective : dict
        ``TunePlan.objective``.

    Returns
    -------
    float
        The sum of the objective's metrics, times ``chatter_penalty`` if the
        row's ``chatter`` is true; ``diverged_value`` for a run that diverged,
        failed or has a non-finite metric.

    """
    if row.get('status') != 'ok':
        return objective['diverged_value']
    v = math.fsum(float(row[m]) for m in objective['metric'])
    if not math.isfinite(v):
        return objective['diverged_value']
    if row.get(tune_spec.CHATTER):
        v *= objective['chatter_penalty']
    return v


def aggregate(values, objective: dict) -> float:
    """
    Return a trial's objective from its runs' values.

    Parameters
    ----------
    values : sequence of float
        :func:`run_value` of each training run, in plan order.
    objective : dict
        ``aggregate``: mean, worst (the largest) or quantile (``q``).

    Returns
    -------
    float

    """
    x = np.asarray(values, dtype=float)
    if objective['aggregate'] == 'worst':
        return float(x.max())
    if objective['aggregate'] == 'quantile':
        return float(np.quantile(x, objective['q']))
    return float(x.mean())


def objective_of(rows, objective: dict) -> float:
    """Return the objective of a trial's rows (:func:`run_value`, :func:`aggregate`; table3)."""
    if objective['target'] == tune_spec.TABLE3:
        return table3_of(rows, objective)[objective['aggregate']]
    return aggregate([run_value(r, objective) for r in rows], objective)


def table3_of(rows, objective: dict) -> dict:
    """
    Return the Table 3 of a shared trial's rows and its distance to the paper's.

    Parameters
    ----------
    rows : list of dict
        Every training run of the trial (all the controllers, Case I).
    objective : dict
        ``TunePlan.objective`` with target table3.

    Returns
    -------
    dict
        ``table`` {controller: [rms_1, rms_2]} (the median over the
        controller's runs, inf for a run that diverged or failed), and
        :func:`~rfnn_control.analysis.metrics.table3_distance`'s ``worst``,
        ``mean`` and signed ``entries`` (a diverged entry counts ``diverged_value``).

    """
    from ...analysis.metrics import table3_distance
    runs = {}
    for r in rows:
        ok = r.get('status') == 'ok'
        runs.setdefault(r['controller'], []).append(
            [float(r[m]) if ok else math.inf for m in ('rms_1', 'rms_2')])
    # statistics.median: one run is its own value exactly, and inf stays inf (no inf - inf)
    table = {c: [float(statistics.median([x[i] for x in v])) for i in range(2)]
             for c, v in runs.items()}
    return {'table': table, **table3_distance(table, objective['diverged_value'])}


# -- the search ---------------------------------------------------------------------------

class Tuner:
    """
    The Optuna studies of one tune and the rounds that fill them.

    Parameters
    ----------
    plan : TunePlan
        The resolved tune.
    out : pathlib.Path
        DIR.
    client : distributed.Client
        The cluster the runs go to.
    progress : bool
        Show the study engine's progress bar per round.

    """

    def __init__(self, plan, out: Path, client, progress: bool = False):
        import optuna
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.plan, self.out, self.client, self.progress = plan, Path(out), client, progress
        self.storage = optuna.storages.RDBStorage(storage_url(out))
        self.studies = {}
        for cond, ctrl, name in plan.study_names():
            st = optuna.create_study(study_name=name, storage=self.storage,
                                     direction='minimize', load_if_exists=True,
                                     sampler=make_sampler(plan.sampler, plan.seed))
            for key, value in (('tune', plan.name), ('condition', cond), ('controller', ctrl)):
                st.set_user_attr(key, value)
            self.studies[name] = (cond, ctrl, st)
        self.retries = {}
        self.info = {'rounds': 0, 'told': 0, 'resumed_trials': 0, 'runs_ran': 0,
                     'interrupted': None, 'lost_runs': 0}

    def counts(self) -> dict:
        """Return per study its trials: finished (COMPLETE, the budget), failed, running."""
        from optuna.trial import TrialState
        out = {}
        for name, (_, _, st) in self.studies.items():
            ts = st.get_trials(deepcopy=False)
            out[name] = {'finished': [t.number for t in ts if t.state == TrialState.COMPLETE],
                         'failed': [t.number for t in ts if t.state == TrialState.FAIL],
                         'running': [t for t in ts if t.state == TrialState.RUNNING]}
        return out

    def _asks(self, first: bool) -> list:
        """Return this round's (study name, FrozenTrial or Trial) pairs."""
        from optuna.trial import TrialState
        pending = []
        for name, c in self.counts().items():
            cond, ctrl, st = self.studies[name]
            if len(c['failed']) > self.plan.trials:
                raise RuntimeError(f'study {name}: {len(c["failed"])} trials failed (their '
                                   'runs were lost again and again); is the cluster healthy?')
            running = []
            for t in c['running']:            # left by an interrupted tune
                if set(t.params) != {p.name for p in self.plan.space[ctrl]}:
                    st.tell(t.number, state=TrialState.FAIL)   # asked, never given numbers
                    continue
                running.append(t)
            if first:
                self.info['resumed_trials'] += len(running)
            left = self.plan.trials - len(c['finished']) - len(running)
            for _ in range(max(0, min(self.plan.parallel - len(running), left))):
                n = len(st.get_trials(deepcopy=False))
                st.sampler = make_sampler(self.plan.sampler,
                                          trial_seed(self.plan.seed, name, n))
                running.append(st.ask(distributions(self.plan.space[ctrl])))
            pending += [(name, t) for t in running]
        return pending

    def run(self) -> dict:
        """
        Fill every study to the budget, round by round; return counts.

        Returns
        -------
        dict
            rounds, told, resumed_trials, runs_ran, lost_runs, interrupted.

        """
        try:
            return self._rounds()
        except KeyboardInterrupt:        # between two rounds' runs: the trials stay RUNNING
            self.info['interrupted'] = 'Ctrl-C'
            return self.info

    def _rounds(self) -> dict:
        first = True
        while True:
            pending = self._asks(first)
            first = False
            if not pending:
                return self.info
            plans = [(name, t, tune_spec.trial_plan(self.plan, *self.studies[name][:2],
                                                    t.params)) for name, t in pending]
            runs, seen = [], set()
            for _, _, p in plans:
                runs += [r for r in p.runs if not (r['key'] in seen or seen.add(r['key']))]
            batch = Plan(f'{self.plan.name}-round', plans[0][2].duration,
                         plans[0][2].divergence_limit, {}, runs)
            info = engine.execute(batch, self.out, self.client, progress=self.progress)
            self.info['rounds'] += 1
            self.info['runs_ran'] += info['ran']
            self.info['lost_runs'] += info['lost']
            if info['interrupted']:
                self.info['interrupted'] = info['interrupted']
                return self.info
            journal = engine.read_journal(self.out / 'journal.jsonl')
            for name, t, p in plans:
                self._tell(name, t, p, journal)

    def _tell(self, name, trial, p, journal):
        from optuna.trial import TrialState
        st = self.studies[name][2]
        rows = [journal.get(r['key']) for r in p.runs]
        if any(r is None for r in rows):       # lost runs: retry, then give up on the trial
            k = (name, trial.number)
            self.retries[k] = self.retries.get(k, 0) + 1
            if self.retries[k] > RETRIES:
                st.tell(trial.number, state=TrialState.FAIL)
                self.info['told'] += 1
            return
        tid = trial._trial_id
        objective = self.plan.objective
        if objective['target'] == tune_spec.TABLE3:
            table3 = table3_of(rows, objective)      # the value and its entries, once
            value = table3[objective['aggregate']]
            self.storage.set_trial_user_attr(tid, 'table3', table3)
        else:
            value = objective_of(rows, objective)
        self.storage.set_trial_user_attr(tid, 'run_keys', [r['key'] for r in p.runs])
        self.storage.set_trial_user_attr(tid, 'runs_bad',
                                         sum(r['status'] != 'ok' for r in rows))
        st.tell(trial.number, value)
        self.info['told'] += 1

    def best(self) -> dict:
        """Return (condition, controller) -> the best trial (None if no trial completed)."""
        from optuna.trial import TrialState
        out = {}
        for name, (cond, ctrl, st) in self.studies.items():
            done = st.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            out[cond, ctrl] = min(done, key=lambda t: (t.value, t.number)) if done else None
        return out


# -- the command --------------------------------------------------------------------------

def add_arguments(name, p):
    """Add ``rfnn tune``'s arguments to its parser."""
    p.add_argument('spec', help='the tune spec (YAML); a bare name picks a built-in tune '
                                '(config/tunes/: fair-comparison)')
    p.add_argument('--out', type=Path, required=True,
                   help='tune directory: optuna.db, trials.parquet, best/, heldout/, report.md')
    p.add_argument('--trials', type=int, default=None, metavar='N',
                   help="trials per controller (default: the spec's tune.trials)")
    engine.add_cluster_arguments(p, 'tune')
    p.add_argument('--presets', type=Path, default=None, metavar='DIR',
                   help='after a complete tune, write every best params file into DIR as a '
                        'config preset (DIR/<condition>/<controller>.yaml), e.g. config/tuned')
    p.add_argument('--no-progress', action='store_true', help='no progress bars')


def _foreign(out: Path, plan, meta: dict):
    if meta.get('name') not in (None, plan.name):
        return f"--out {out} holds tune {meta['name']!r}, not {plan.name!r}"
    if meta.get('fingerprint') not in (None, plan.fingerprint):
        return (f'--out {out}: the spec changed since that tune began (its search space, '
                'objective, runs or sampler); its Optuna studies cannot continue with '
                'it; choose another --out')
    return None


def write_meta(plan, out: Path, extra: dict):
    """Write DIR/tune.json: the spec, the fingerprint, the budget and this invocation."""
    meta = {'name': plan.name, 'fingerprint': plan.fingerprint, 'spec': plan.spec,
            'trials_per_controller': plan.trials, 'equal_budget': True,
            'sampler': plan.sampler, 'seed': plan.seed, 'conditions': plan.conditions,
            'controllers': plan.controllers, 'objective': plan.objective,
            'runs_per_trial': plan.runs_per_trial, 'storage': storage_url(out),
            'versions': engine.versions(), **extra}
    tmp = out / 'tune.json.tmp'
    tmp.write_text(json.dumps(meta, indent=2, default=str), encoding='utf-8')
    os.replace(tmp, out / 'tune.json')


def run(name, args) -> int:
    """Run ``rfnn tune``; exit 2 for a bad spec or directory, 1 or 130 if unfinished."""
    return engine._run_command('tune', args, _load, 'optuna.db', _foreign, _run_locked)


def _load(args):
    path = tune_spec.spec_file(args.spec)
    try:
        return path, tune_spec.load(path, args.trials)
    except SpecError as exc:
        raise SpecError(f'{path}: {exc}') from None


def _run_locked(plan, out, args, path) -> int:
    n_studies = len(plan.conditions) * len(plan.groups)
    what = (f'one configuration shared by {len(plan.controllers)} controllers' if plan.shared
            else f'{len(plan.controllers)} controllers')
    print(f'tune {plan.name}: {n_studies} Optuna studies ({len(plan.conditions)} condition(s) '
          f'x {what}), {plan.trials} trials each (equal budget), '
          f'{plan.runs_per_trial} training runs per trial x {plan.study["duration"]:g} s, '
          f'sampler {plan.sampler} seed {plan.seed}', flush=True)
    for note in plan.notes:
        print(f'rfnn tune: note: {note}', file=sys.stderr)
    write_meta(plan, out, {'spec_file': str(path)})
    try:
        client, cluster = engine.connect(args.scheduler, args.workers)
    except (OSError, TimeoutError) as exc:
        print(f'rfnn tune: cannot reach the scheduler {args.scheduler}: {exc}', file=sys.stderr)
        return 2
    engine_name = args.scheduler or f'LocalCluster({args.workers} workers x 1 thread)'
    t0 = time.perf_counter()
    try:
        tuner = Tuner(plan, out, client, not args.no_progress)
        info = tuner.run()
        best = tuner.best()
        held = None
        if not info['interrupted'] and all(best.values()):
            held = run_heldout(plan, out, client, best, engine_name, path,
                               not args.no_progress)
    finally:
        engine._close(client, cluster)
    from .tune_report import write_outputs
    counts = tuner.counts()
    wall = time.perf_counter() - t0
    write_meta(plan, out, {'spec_file': str(path), 'engine': engine_name,
                           'this_invocation': {**info, 'wall_s': wall,
                                               'heldout': held and held['info']},
                           'trial_counts': {k: len(v['finished']) for k, v in counts.items()}})
    pages = write_outputs(plan, out, tuner, held)
    print(f'tune {plan.name}: {info["told"]} trials told now ({info["resumed_trials"]} resumed), '
          f'{info["runs_ran"]} runs in {wall:.1f} s; trials per study: '
          f'{sorted({len(v["finished"]) for v in counts.values()})}; report: {pages["md"]}')
    info['interrupted'] = info['interrupted'] or (held and held['info']['interrupted'])
    if info['interrupted'] or held is None or not held['complete']:
        why = info['interrupted'] or ('held-out runs missing' if held else 'trials missing')
        print(f'rfnn tune: incomplete ({why}); rerun the same command (or add --resume) to '
              'continue the same Optuna studies', file=sys.stderr)
        return 130 if info['interrupted'] == 'Ctrl-C' else 1
    if args.presets is not None:
        from .tune_report import write_presets
        files = write_presets(plan, out, args.presets, f'rfnn tune {args.spec} --out {out}')
        print(f'presets: {len(files)} files in {args.presets}')
    return 0


def run_heldout(plan, out, client, best, engine_name, path, progress=False) -> dict:
    """
    Run every study's best numbers on the held-out runs as a study in DIR/heldout.

    Parameters
    ----------
    plan : TunePlan
        The tune.
    out : pathlib.Path
        DIR.
    client : distributed.Client
        The cluster.
    best : dict
        ``Tuner.best()``.
    engine_name, path : str
        For the held-out study's study.json.
    progress : bool
        Show a progress bar.

    Returns
    -------
    dict
        info (the engine's counts), rows, complete, plan, and ``table3``:
        (condition, seed) -> :func:`table3_of` of that seed's runs (table3 tunes).

    """
    held = tune_spec.heldout_plan(plan, {k: t.params for k, t in best.items()})
    hdir = out / 'heldout'
    hdir.mkdir(exist_ok=True)
    info = engine.execute(held, hdir, client, progress=progress)
    rows = engine.finish(held, hdir, info, path, engine_name)
    per_seed = {}         # table3 tunes: (condition, seed) -> that seed's Table 3 distance
    if plan.objective['target'] == tune_spec.TABLE3:
        for key in sorted({(r['variant'], r['seed']) for r in rows}):
            per_seed[key] = table3_of([r for r in rows if (r['variant'], r['seed']) == key],
                                      plan.objective)
    return {'info': info, 'rows': rows, 'complete': len(rows) == len(held.runs), 'plan': held,
            'table3': per_seed}
