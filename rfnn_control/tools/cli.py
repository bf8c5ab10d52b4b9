"""
The ``rfnn`` command: one subcommand per job, each implemented in its own module.

Each module named in COMMANDS provides ``add_arguments(name, parser)`` and
``run(name, args) -> int``; it is imported only when its subcommand runs, so
``rfnn reproduce`` never loads ROS.
"""
from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    'reproduce': ('rfnn_control.tools.reproduce', "run the paper's cases in-process: results.json, Table 3, figures"),
    'sim': ('rfnn_control.tools.suite', 'run plant, controller, trajectory and recorder as ROS 2 processes'),
    'analyze': ('rfnn_control.analysis.report', 'metrics, figures and a report from one recording'),
    'compare': ('rfnn_control.analysis.report', 'Table 3 and overlaid errors from several recordings'),
    'bench': ('rfnn_control.tools.bench', "benchmarks: core speed, the suite's loop, the recorder"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='rfnn', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        try:
            importlib.import_module(module).add_arguments(name, p)
        except ImportError as exc:   # a subcommand whose dependencies are missing
            p.set_defaults(_import_error=exc)
        p.set_defaults(_module=module)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, '_import_error', None):
        print(f'rfnn {args.command}: cannot run: {args._import_error}', file=sys.stderr)
        return 2
    return int(importlib.import_module(args._module).run(args.command, args) or 0)


if __name__ == '__main__':
    sys.exit(main())
