"""The ``rfnn`` command: ``--help`` loads no heavy layer, each subcommand its own arguments."""
import json
import subprocess
import sys

import pytest
from rfnn_control.tools.cli import COMMANDS

PROBE = """
import contextlib, io, json, sys
from rfnn_control.tools.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        main(sys.argv[1:])
    except SystemExit as exc:
        code = exc.code
heavy = [m for m in ('numba', 'matplotlib', 'rclpy', 'rosbags', 'mcap') if m in sys.modules]
print(json.dumps({'code': code, 'heavy': heavy, 'help': out.getvalue()}))
"""


def probe(*argv):
    proc = subprocess.run([sys.executable, '-c', PROBE, *argv], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def test_top_level_help_lists_every_subcommand_without_loading_them():
    r = probe('--help')
    assert r['code'] == 0
    assert r['heavy'] == []
    for name in COMMANDS:
        assert name in r['help']


@pytest.mark.parametrize('name', sorted(COMMANDS))
def test_a_named_subcommand_shows_its_own_arguments(name):
    r = probe(name, '--help')
    assert r['code'] == 0
    assert '--' in r['help'].split('options:', 1)[1].replace('--help', '')   # its own options


def test_reproduce_help_does_not_load_ros():
    assert 'rclpy' not in probe('reproduce', '--help')['heavy']


def test_an_unknown_subcommand_is_a_usage_error():
    proc = subprocess.run([sys.executable, '-m', 'rfnn_control.tools.cli', 'nosuch'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "invalid choice: 'nosuch'" in proc.stderr
