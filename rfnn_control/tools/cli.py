"""
The ``rfnn`` command: one subcommand per job, each implemented in its own module.

Each module named in COMMANDS provides ``add_arguments(name, parser)`` and
``run(name, args) -> int``. Only the named subcommand's module is imported,
to add its arguments and run it, so ``rfnn --help`` loads neither numba,
matplotlib nor rclpy, and ``rfnn reproduce`` never loads ROS.
"""
from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    'reproduce': ('rfnn_control.tools.experiments.reproduce',
                  "run the paper's cases in-process: results.json, Table 3, figures"),
    'sim': ('rfnn_control.tools.sim.suite',
            'run plant, controller, trajectory and recorder as ROS 2 processes'),
    'analyze': ('rfnn_control.tools.report_cli',
                'metrics, figures and a report from one recording'),
    'compare': ('rfnn_control.tools.report_cli',
                'Table 3 and overlaid errors from several recordings'),
    'bench': ('rfnn_control.tools.bench.bench',
              "benchmarks: core speed, the suite's loop, the recorder"),
    'export': ('rfnn_control.tools.report_cli',
               'copy a recording with the robot model and transforms for Foxglove/RViz'),
    'animate': ('rfnn_control.tools.animate',
                'a GIF or MP4 of the arm moving, from a recording'),
    'study': ('rfnn_control.tools.study.study',
              'thousands of in-process runs on Dask: runs.parquet, study.json, report.md'),
    'tune': ('rfnn_control.tools.tune.tuner',
             'Optuna on Dask: every controller tuned on the same budget, judged held out'),
    'params': ('rfnn_control.tools.paramdoc',
               'the parameter tables of docs/parameters.md, generated from the schema'),
}


def named_command(argv) -> str | None:
    """
    Return the subcommand an argument list names, or None.

    Parameters
    ----------
    argv : list of str
        The arguments after ``rfnn``.

    Returns
    -------
    str or None
        The first argument that is not an option, if it is in ``COMMANDS``.

    """
    for arg in argv:
        if not arg.startswith('-'):
            return arg if arg in COMMANDS else None
    return None


def build_parser(argv=()) -> argparse.ArgumentParser:
    """
    Build the parser; only the subcommand ``argv`` names gets its arguments.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after ``rfnn``; empty lists the subcommands only.

    Returns
    -------
    argparse.ArgumentParser
        The ``rfnn`` parser with one subparser per entry of ``COMMANDS``.

    """
    parser = argparse.ArgumentParser(prog='rfnn', description=__doc__.splitlines()[1])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    named = named_command(list(argv))
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if name != named:
            continue
        try:
            importlib.import_module(module).add_arguments(name, p)
        except ImportError as exc:   # a subcommand whose dependencies are missing
            p.set_defaults(_import_error=exc)
    return parser


def main(argv=None) -> int:
    """
    Run the ``rfnn`` command.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``rfnn`` (``sys.argv[1:]`` when None).

    Returns
    -------
    int
        Exit code: the subcommand's, 2 for a usage error or missing dependency.

    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    if getattr(args, '_import_error', None):
        print(f'rfnn {args.command}: cannot run: {args._import_error}', file=sys.stderr)
        return 2
    return int(importlib.import_module(args._module).run(args.command, args) or 0)


if __name__ == '__main__':
    sys.exit(main())
