"""
Parameters of the nodes: declared from the schema, validated on every change.

``declare_parameters`` declares exactly ``core.params.SCHEMAS[node]`` with
config/paper.yaml's values as defaults; ``config_dir`` finds config/ in a
source tree, a pip install or a colcon install.
"""
from __future__ import annotations

import array
import os
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from ..core import params as P


def config_dir() -> Path:
    """config/ of the source tree, $RFNN_CONFIG_DIR, the ament index, or the
    share/ folder of the prefix this package is installed in (colcon)."""
    try:
        return P.default_config_dir()
    except FileNotFoundError:
        pass
    candidates = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / 'share' / 'rfnn_control' / 'config')
    here = Path(__file__).resolve()
    # <prefix>/lib/pythonX.Y/site-packages/rfnn_control/ros/common.py
    if len(here.parents) > 5:
        candidates.append(here.parents[5] / 'share' / 'rfnn_control' / 'config')
    for c in candidates:
        if (c / 'paper.yaml').is_file():
            return c
    raise FileNotFoundError("cannot find rfnn_control's config/paper.yaml; set RFNN_CONFIG_DIR")


def _plain(value):
    """rclpy parameter values to plain Python (arrays to lists)."""
    if isinstance(value, (array.array, tuple)):
        return list(value)
    return value


def declare_parameters(node, node_name: str, live: tuple = (), on_change=None) -> dict:
    """Declare exactly SCHEMAS[node_name] with config/paper.yaml's values as
    defaults (overridden by --params-file / -p), validate them, and keep
    validating on every later change.

    Raises ParameterError (its message names parameter and value) at start-up.
    Later changes: a bad value is rejected with that message; a good value is
    accepted only for the names in ``live`` (the rest are read once, at
    start-up, to build the plant / controller / reference) and then passed to
    ``on_change(validated_params)``.
    """
    defaults = P.load_config(config_dir() / 'paper.yaml')[node_name]
    schema = P.SCHEMAS[node_name]
    desc = ParameterDescriptor(dynamic_typing=True)
    for name in schema:
        node.declare_parameter(name, defaults[name], desc)
    values = {name: _plain(node.get_parameter(name).value) for name in schema}
    current = P.validate(node_name, values)
    state = {'params': current}

    def callback(changes):
        new = dict(state['params'])
        touched = []
        for p in changes:
            if p.name in schema:
                new[p.name] = _plain(p.value)
                touched.append(p.name)
        if not touched:
            return SetParametersResult(successful=True)
        try:
            validated = P.validate(node_name, new)
        except P.ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        fixed = [n for n in touched if n not in live and validated[n] != state['params'][n]]
        if fixed:
            return SetParametersResult(
                successful=False,
                reason=f'{node_name}: parameter(s) {fixed} are read at start-up; restart the node '
                       f"to change them (changeable while running: {list(live) or 'none'})")
        state['params'] = validated
        if on_change is not None:
            on_change(validated)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
    return current
