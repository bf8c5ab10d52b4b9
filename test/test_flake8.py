# Copyright 2026 rfnn_control developers. Licensed under the Apache License 2.0.
"""The ament_flake8 linter every ROS 2 package runs, over the package's Python files."""
from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    paths = [str(ROOT / p) for p in ('rfnn_control', 'test', 'setup.py')]
    rc, errors = main_with_errors(argv=paths)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
