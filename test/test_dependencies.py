"""
Every third-party package the code imports is declared: package.xml, else pip-only.

A user of a ROS 2 install runs `rosdep install --from-paths src` and gets what package.xml
names; what no rosdep rule covers must be named as pip-only (package.xml's comment,
requirements.txt and docs/nodes.md) so it is never a surprise at run time.
"""
import ast
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROSDEP_CHECK = ROOT.parent / 'shared' / 'rosdep' / 'check'

# import name -> ('key', rosdep key in package.xml) or ('pip', PyPI name, why no key)
DECLARED = {
    'rclpy': ('key', 'rclpy'),
    'rcl_interfaces': ('key', 'rcl_interfaces'),
    'lifecycle_msgs': ('key', 'lifecycle_msgs'),
    'rosidl_parser': ('key', 'rosidl_parser'),
    'builtin_interfaces': ('key', 'builtin_interfaces'),
    'sensor_msgs': ('key', 'sensor_msgs'),
    'std_msgs': ('key', 'std_msgs'),
    'trajectory_msgs': ('key', 'trajectory_msgs'),
    'geometry_msgs': ('key', 'geometry_msgs'),
    'rosgraph_msgs': ('key', 'rosgraph_msgs'),
    'diagnostic_msgs': ('key', 'diagnostic_msgs'),
    'numpy': ('key', 'python3-numpy'),
    'numba': ('key', 'python3-numba'),
    'yaml': ('key', 'python3-yaml'),
    'matplotlib': ('key', 'python3-matplotlib'),
    'tqdm': ('key', 'python3-tqdm'),
    'markdown': ('key', 'python3-markdown'),
    'rosbags': ('key', 'python3-rosbags-pip'),
    'mcap_ros2': ('key', 'mcap-ros2-support'),
    'mcap': ('key', 'mcap-ros2-support'),          # its dependency
    'lz4': ('key', 'python3-rosbags-pip'),         # a dependency of rosbags and mcap
    'zstandard': ('key', 'mcap-ros2-support'),     # a dependency of mcap
    'backports': ('key', 'python3-rosbags-pip'),   # backports.zstd, a dependency of rosbags
    'dask': ('pip', 'dask'),
    'distributed': ('pip', 'dask'),
    'pyarrow': ('pip', 'pyarrow'),
    'optuna': ('pip', 'optuna'),
    'foxglove': ('pip', 'foxglove-sdk'),
    'imageio_ffmpeg': ('pip', 'imageio-ffmpeg'),
}


def _third_party_imports():
    stdlib = set(sys.stdlib_module_names)
    found = {}
    for path in sorted((ROOT / 'rfnn_control').rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in stdlib and top not in ('rfnn_control', '__future__'):
                    found.setdefault(top, path.relative_to(ROOT))
    return found


def _package_xml_keys():
    root = ET.parse(ROOT / 'package.xml').getroot()
    return {e.text.strip() for e in root if e.tag.endswith('depend')}


def test_every_imported_package_is_declared():
    undeclared = {m: str(p) for m, p in _third_party_imports().items() if m not in DECLARED}
    assert not undeclared, f'imported but not declared (add to package.xml or pip-only): ' \
                           f'{undeclared}'


def test_rosdep_keys_are_in_package_xml_and_pip_only_ones_are_named():
    keys = _package_xml_keys()
    package_xml = (ROOT / 'package.xml').read_text()
    requirements = (ROOT / 'requirements.txt').read_text().lower()
    docs = (ROOT / 'docs' / 'nodes.md').read_text()
    for module, decl in DECLARED.items():
        if decl[0] == 'key':
            assert decl[1] in keys, f'{module}: rosdep key {decl[1]!r} missing from package.xml'
        else:
            pip = decl[1]
            assert pip in package_xml, f'{module}: pip-only {pip!r} not named in package.xml'
            assert f'\n{pip}' in requirements or f'\n{pip}[' in requirements, \
                f'{module}: pip-only {pip!r} not pinned in requirements.txt'
            assert f'`{pip}`' in docs, f'{module}: pip-only {pip!r} not in docs/nodes.md'


@pytest.mark.skipif(not ROSDEP_CHECK.exists(),
                    reason=f'{ROSDEP_CHECK} (the local rosdep database) is not on this machine')
def test_package_xml_keys_resolve_with_rosdep_for_jazzy_on_noble():
    rosdep = shutil.which('rosdep', path=str(Path(sys.executable).parent))
    assert rosdep, 'rosdep is pinned in requirements.txt and must be installed'
    out = subprocess.run([str(ROSDEP_CHECK), str(ROOT)], capture_output=True, text=True,
                         env={'ROSDEP': rosdep, 'PATH': '/usr/bin:/bin'}, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'keys resolve on ubuntu:noble (jazzy)' in out.stdout
