# Copyright 2026 rfnn_control developers. Licensed under the Apache License 2.0.
"""The ament_flake8 linter every ROS 2 package runs, over the package's Python files."""
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # in a process of its own: flake8 forks workers, and a fork of a process that
    # other tests left with rclpy's threads running can crash
    paths = [str(ROOT / p) for p in ('rfnn_control', 'test', 'setup.py')]
    code = 'import sys; from ament_flake8.main import main; sys.exit(main(argv=sys.argv[1:]))'
    res = subprocess.run([sys.executable, '-c', code, *paths], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, 'code style errors / warnings:\n' + res.stdout + res.stderr
