"""
The command lines of ``rfnn analyze``, ``rfnn compare`` and ``rfnn export``.

The logic lives in ``analysis.report`` and ``bag.export``; what each writes:
docs/analysis.md and docs/visualization.md. Reading or exporting a bag shows its
progress (:mod:`.progress`); problems with a bag are said on stderr, naming the bag and
what is lost.
"""
from __future__ import annotations

from pathlib import Path
import sys

from .progress import Progress
from ..analysis.metrics import DEFAULT_TRANSIENT
from ..analysis.report import analyze_recording, compare_recordings
from ..analysis.report_pages import _fmt, percent_of
from ..bag.export import export_bag, ExportError
from ..bag.reader import BagError, JOINT_STATES, read_bag, TOPICS
from ..core.params import CASES
from ..interfaces import REFERENCE_PATH, TF


def _parse_remap(items):
    out = {}
    for it in items or ():
        if ':=' not in it:
            raise ValueError(f'--remap {it!r}: expected CONTRACT_TOPIC:=BAG_TOPIC')
        a, b = it.split(':=', 1)
        out['/' + a.strip('/')] = '/' + b.strip('/')
    return out


def add_arguments(name: str, parser) -> None:
    """
    Declare the options of ``rfnn analyze``, ``rfnn compare`` or ``rfnn export``.

    Parameters
    ----------
    name : str
        ``analyze``, ``compare`` or ``export``.
    parser : argparse.ArgumentParser
        The subcommand's parser.

    """
    if name == 'export':
        _export_arguments(parser)
        return
    if name == 'analyze':
        parser.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or a bare '
                                        '.mcap file')
    else:
        parser.add_argument('bags', nargs='+',
                            help='recordings to compare; the first is the reference')
        parser.add_argument('--labels', nargs='+',
                            help='one label per bag (default: from the recorded metadata)')
    parser.add_argument('--out', required=True, help='output directory')
    parser.add_argument('--transient', type=float, default=DEFAULT_TRANSIENT,
                        help='seconds excluded from the after-transient numbers '
                             f'(default {DEFAULT_TRANSIENT})')
    parser.add_argument('--case', choices=CASES,
                        help="the case, when the bag does not record it (marks Case III's "
                             'instants)')
    parser.add_argument('--remap', nargs='+', metavar='TOPIC:=BAG_TOPIC',
                        help='topics recorded under other names, e.g. '
                             '/joint_states:=/arm/joint_states')
    if name == 'analyze':
        parser.add_argument('--check-sim', action='store_true',
                            help='also re-run the recorded case in-process and compare the '
                                 'numbers')
        parser.add_argument('--no-figures', action='store_true',
                            help='metrics and report only (faster)')


def _export_arguments(parser) -> None:
    parser.add_argument('bag', help='rosbag2 directory (metadata.yaml + .mcap) or a bare .mcap')
    parser.add_argument('--out', required=True, help='the new rosbag2 directory (must not exist)')
    parser.add_argument('--urdf', default=None,
                        help="a URDF to use (default: the bag's /robot_description, else one "
                             'generated from the recorded config or config/paper.yaml)')


def _run_export(args) -> int:
    with Progress(None, f'exporting {Path(args.bag).name}', 'msg', scale=True) as bar:
        try:
            summary = export_bag(args.bag, args.out, urdf=args.urdf, progress=bar.set)
        except ExportError as exc:
            _say(f'rfnn export: {exc}')
            return 2
    for n in summary['notes']:
        _say(f'rfnn export: note: {n}')
    c = summary['counts']
    print(f"exported: {summary['out']}  (URDF {summary['urdf_from']}; {c[TF]} /tf messages"
          + ('' if REFERENCE_PATH in c else '; no reference path') + ')')
    return 0


def _say(msg):
    print(msg, file=sys.stderr)


def _load(path, remap, cmd):
    with Progress(None, f'reading {Path(path).name}', 'msg', scale=True) as bar:
        try:
            return read_bag(path, remap=remap, progress=bar.set)
        except BagError as exc:
            _say(f'rfnn {cmd}: {exc}')
            return None


def _explain(rec, cmd):
    """Tell the user, on stderr, what the bag lacks and what that costs."""
    p = rec.path
    if rec.status != 'complete':
        _say(f'rfnn {cmd}: {p}: {rec.status}')
    for n in rec.notes:
        _say(f'rfnn {cmd}: {p}: {n}')
    present = [t for t in TOPICS if t not in rec.missing]
    if not present:
        other = (', '.join(f'{t} ({ty})' for t, ty in sorted(rec.topic_types.items()))
                 or 'no topics')
        _say(f"rfnn {cmd}: {p}: none of the suite's topics ({', '.join(TOPICS)}) is in this "
             f'bag; it holds {other}. Not a recording of the rfnn_control suite? If its topics '
             'were remapped, pass --remap /joint_states:=/your/joint_states etc.')
        js_like = [t for t, ty in rec.topic_types.items() if ty == TOPICS[JOINT_STATES]]
        if js_like:
            _say(f"rfnn {cmd}: {p}: JointState topics in the bag: {', '.join(js_like)}")
        return
    used = set(TOPICS) | set(rec.remap.values())
    for t, why in rec.missing.items():
        alt = [x for x, ty in sorted(rec.topic_types.items())
               if ty == TOPICS[t] and x not in used]
        hint = (f" (the bag has {TOPICS[t]} on {', '.join(alt)}: remapped? "
                f'try --remap {t}:={alt[0]})') if alt else ''
        _say(f'rfnn {cmd}: {p}: missing topic {t} — lost: {why}{hint}')


def run(name: str, args) -> int:
    """
    Run ``rfnn analyze``, ``rfnn compare`` or ``rfnn export``.

    Parameters
    ----------
    name : str
        ``analyze``, ``compare`` or ``export``.
    args : argparse.Namespace
        The options of :func:`add_arguments`.

    Returns
    -------
    int
        Exit code: 0 when something was computed, 1 when nothing could be, 2 for
        bad options.

    """
    if name == 'export':
        return _run_export(args)
    try:
        remap = _parse_remap(args.remap)
    except ValueError as exc:
        _say(f'rfnn {name}: {exc}')
        return 2
    if name == 'analyze':
        return _run_analyze(args, remap)
    return _run_compare(args, remap)


def _run_analyze(args, remap) -> int:
    rec = _load(args.bag, remap, 'analyze')
    if rec is None:
        return 1
    _explain(rec, 'analyze')
    if rec.status == 'empty':
        _say(f'rfnn analyze: {args.bag}: empty: the bag holds no messages; nothing to analyse')
        return 1
    m = analyze_recording(rec, args.out, transient=args.transient, case=args.case,
                          check_sim=args.check_sim, draw=not args.no_figures)
    out = Path(args.out)
    if len(rec.missing) < len(TOPICS):
        for what, why in m['not_computed'].items():
            _say(f'rfnn analyze: not computed: {what}: {why}')
    if not m['computed']:
        _say(f'rfnn analyze: nothing could be computed from {args.bag}; '
             f"message counts are in {out / 'metrics.json'}")
        return 1
    print(f"report: {out / 'report.md'}")
    print(f"page: {out / 'report.html'}")
    print(f"metrics: {out / 'metrics.json'}")
    tr = m['tracking']
    for j in ('joint1', 'joint2'):
        if j in tr:
            print(f"  {j}: RMS error {_fmt(tr[j]['rms'])} rad, "
                  f"max {_fmt(tr[j]['max_abs'])} rad")
    og = (m.get('timing') or {}).get('outages')
    if og and og['count']:
        print(f"  outages: {og['count']} (listed in report.md; "
              f"{og['diagnostics']['missed']} not described by the plant)")
    cs = m.get('check_sim')
    if cs:
        print('  in-process check: '
              + (f"max difference {_fmt(cs['max_abs_diff'])}" if cs.get('done') else cs['why']))
    return 0


def _run_compare(args, remap) -> int:
    if args.labels and len(args.labels) != len(args.bags):
        _say(f'rfnn compare: {len(args.labels)} labels for {len(args.bags)} bags')
        return 2
    recs, labels = [], []
    for i, b in enumerate(args.bags):
        rec = _load(b, remap, 'compare')
        if rec is None:
            continue
        _explain(rec, 'compare')
        if rec.status == 'empty':
            _say(f'rfnn compare: {b}: empty: skipped')
            continue
        recs.append(rec)
        if args.labels:
            labels.append(args.labels[i])
    if not recs:
        _say('rfnn compare: no readable recording')
        return 1
    res = compare_recordings(recs, args.out, labels=labels or None, transient=args.transient,
                             case=args.case)
    if all(r['rms_link1'] is None and r['rms_link2'] is None for r in res['table3']):
        _say('rfnn compare: no tracking error could be computed from any bag')
        return 1
    out = Path(args.out)
    print(f"table: {out / 'compare.md'}")
    print(f"page: {out / 'compare.html'}")
    for r in res['table3']:
        print(f"  {r['label']}: link1 {_fmt(r['rms_link1'], '.3g')} rad "
              f"({percent_of(r['reduction_link1_percent'])} of the first's), "
              f"link2 {_fmt(r['rms_link2'], '.3g')} rad "
              f"({percent_of(r['reduction_link2_percent'])})")
    return 0
