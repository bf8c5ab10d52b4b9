# Copyright 2026 rfnn_control developers. Licensed under the Apache License 2.0.
"""The ament_pep257 docstring linter every ROS 2 package runs."""
from pathlib import Path

from ament_pep257.main import main
import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[str(ROOT / 'rfnn_control'), str(ROOT / 'test')])
    assert rc == 0, 'Found code style errors / warnings'
