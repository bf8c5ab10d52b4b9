"""
``rfnn params``: the parameter tables of docs/parameters.md, generated from the schema.

The tables come from ``core.params.SCHEMAS`` (type, unit, range, live or
read-only, description) and config/paper.yaml (the defaults), so the docs
cannot drift from what the nodes declare: ``rfnn params --check
docs/parameters.md`` exits 1 when the file differs (a test runs it).
No ROS is imported.
"""
from __future__ import annotations

from pathlib import Path
import sys

from ..core import params as P

DOC = Path(__file__).resolve().parents[2] / 'docs' / 'parameters.md'
OTHER_FILES = ('constrained.yaml', 'realtime.yaml')
COMMAND = 'rfnn params --out docs/parameters.md'

_INTRO = f"""\
# Parameters

Generated from `rfnn_control/core/params.py` (`SCHEMAS`) and `config/paper.yaml` by
`{COMMAND}`; do not edit by hand (`rfnn params --check docs/parameters.md`
and `test/test_parameters.py` fail when this file differs from the schema).

Every node declares exactly these parameters, each with a `ParameterDescriptor`
carrying the description and unit, the type, the range (`FloatingPointRange` /
`IntegerRange` for scalars) and `read_only`, so `ros2 param describe /plant_node m1`
says what a parameter is, and rclpy itself refuses a read-only parameter or an
out-of-range scalar. ROS ranges are closed: an open bound such as (0, inf) is
declared as [0, inf] and the exact check (and every array's) is the node's own
validation, which names the parameter, the value and what is allowed.

Columns: **default** is config/paper.yaml's value (`/**` entries are shared by every
node); **range** is closed `[a, b]` or open `(a, b)`, per element for arrays, or the
allowed strings; **live** parameters are applied by the running node when set
(`ros2 param set`), **read-only** ones are read once, at start-up (pass them with
`--ros-args -p` or `--params-file`). Units: `Nm` newton metres, `1/s` per second,
`-` dimensionless. Equation numbers are the paper's (Park & Han 2011).
"""


def _cell(text: str) -> str:
    return str(text).replace('|', '\\|')


def _value(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        text = f'{v:.12g}' if float(f'{v:.12g}') == v else repr(v)
        return text if any(c in text for c in '.en') else text + '.0'    # a double shows it
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_value(x) for x in v) + ']'
    if isinstance(v, str):
        return f'"{v}"'
    return str(v)


def node_table(node: str, defaults: dict) -> str:
    """
    Return the markdown table of one node's parameters.

    Parameters
    ----------
    node : str
        One of ``core.params.NODES``.
    defaults : dict
        ``{name: value}``, the node's validated config/paper.yaml values.

    Returns
    -------
    str
        A header row and one row per parameter, in schema order.

    """
    rows = ['| name | type | default | unit | range | live | description |',
            '|---|---|---|---|---|---|---|']
    for name, spec in P.SCHEMAS[node].items():
        cells = (f'`{name}`', spec.type_text(), f'`{_value(defaults[name])}`',
                 spec.unit or '-', spec.range_text() or '-',
                 'read-only' if spec.read_only else '**live**', spec.description)
        rows.append('| ' + ' | '.join(_cell(c) for c in cells) + ' |')
    return '\n'.join(rows) + '\n'


def _rules(node: str) -> str:
    rules = P.cross_checks(node)
    if not rules:
        return ''
    lines = [f'- {_cell(r.rule)} (`{r.names[0]}` with `{r.names[1]}`)' for r in rules]
    return '\nRules between parameters, checked at start-up and on every change:\n\n' + \
        '\n'.join(lines) + '\n'


def _overrides(config: Path) -> str:
    out = ['## Other parameter files\n',
           'Loaded after paper.yaml (a later `--params-file` overrides); they change only:\n']
    for fname in OTHER_FILES:
        raw = P.load_yaml(config / fname)
        items = [f'`{node}` `{k}` = `{_value(v)}`' for node in P.NODES
                 for k, v in ((raw.get(node) or {}).get('ros__parameters') or {}).items()]
        out.append(f'- `config/{fname}`: ' + ', '.join(items) + '.')
    return '\n'.join(out) + '\n'


def markdown(config: Path | None = None) -> str:
    """
    Return the text of docs/parameters.md.

    Parameters
    ----------
    config : pathlib.Path, optional
        The folder holding paper.yaml and the other parameter files
        (default: ``core.params.default_config_dir()``).

    Returns
    -------
    str
        The introduction, one section per node, the other files' overrides.

    """
    config = P.default_config_dir() if config is None else Path(config)
    defaults = P.load_config(config / 'paper.yaml')
    parts = [_INTRO]
    for node in P.NODES:
        live = ', '.join(f'`{n}`' for n in P.live_parameters(node)) or 'none'
        logged = ', '.join(f'`{n}`' for n in P.logged_only_parameters(node)) or 'none'
        parts.append(f'## {node}\n\nLive: {live}.\n\nNot in the compiled study loop (a '
                     f'study run that changes one takes the logged path): {logged}.\n\n'
                     f'{node_table(node, defaults[node])}{_rules(node)}')
    parts.append(_overrides(config))
    return '\n'.join(parts)


def add_arguments(name, parser):
    """
    Add the options of ``rfnn params``.

    Parameters
    ----------
    name : str
        The subcommand's name.
    parser : argparse.ArgumentParser
        Its parser.

    """
    parser.add_argument('--out', type=Path, default=None, metavar='FILE',
                        help='write the markdown to FILE (default: print it)')
    parser.add_argument('--check', type=Path, default=None, metavar='FILE',
                        help='exit 1 if FILE differs from the generated text '
                             '(e.g. docs/parameters.md)')


def run(name, args) -> int:
    """
    Print, write or check the generated parameter docs.

    Parameters
    ----------
    name : str
        The subcommand's name.
    args : argparse.Namespace
        ``out`` and ``check`` from :func:`add_arguments`.

    Returns
    -------
    int
        0, or 1 when ``--check`` finds a difference, 2 for an unwritable file.

    """
    text = markdown()
    if args.check is not None:
        have = args.check.read_text(encoding='utf-8') if args.check.is_file() else None
        if have != text:
            why = 'does not exist' if have is None else 'differs from the schema'
            print(f'rfnn {name}: {args.check} {why}; regenerate it with `{COMMAND}`',
                  file=sys.stderr)
            return 1
        return 0
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        args.out.write_text(text, encoding='utf-8')
    except OSError as exc:
        print(f'rfnn {name}: cannot write {args.out}: {exc.strerror}', file=sys.stderr)
        return 2
    return 0
