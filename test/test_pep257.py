# Copyright 2026 rfnn_control developers. Licensed under the Apache License 2.0.
"""The ament_pep257 docstring linter every ROS 2 package runs."""
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    paths = [str(ROOT / p) for p in ('rfnn_control', 'test')]
    code = 'import sys; from ament_pep257.main import main; sys.exit(main(argv=sys.argv[1:]))'
    res = subprocess.run([sys.executable, '-c', code, *paths], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, 'docstring style errors:\n' + res.stdout + res.stderr
