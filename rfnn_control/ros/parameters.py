"""
Parameters of the nodes: declared from the schema, self-describing, validated on change.

The rules a user sees: docs/nodes.md, "Lifecycle (managed nodes)" (the parameter
paragraphs). ``config_dir`` finds config/ in a source tree, a pip install or colcon's.
"""
from __future__ import annotations

import array
from contextlib import suppress
import math
import os
from pathlib import Path
import time

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.parameter import Parameter

from ..core import params as P
from ..interfaces import PARAMETER_EVENTS

_TYPES = {'float': ParameterType.PARAMETER_DOUBLE, 'int': ParameterType.PARAMETER_INTEGER,
          'bool': ParameterType.PARAMETER_BOOL, 'str': ParameterType.PARAMETER_STRING,
          'floats': ParameterType.PARAMETER_DOUBLE_ARRAY,
          'strs': ParameterType.PARAMETER_STRING_ARRAY}


def config_dir() -> Path:
    """
    Return config/ of the source tree, $RFNN_CONFIG_DIR, the ament index or share/.

    The last is the share/ folder of the prefix this package is installed in (colcon).

    Returns
    -------
    pathlib.Path
        The folder holding paper.yaml.

    """
    with suppress(FileNotFoundError):
        return P.default_config_dir()
    prefixes = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    candidates = [Path(p) / 'share' / 'rfnn_control' / 'config' for p in prefixes if p]
    here = Path(__file__).resolve()
    # <prefix>/lib/pythonX.Y/site-packages/rfnn_control/ros/parameters.py
    if len(here.parents) > 5:
        candidates.append(here.parents[5] / 'share' / 'rfnn_control' / 'config')
    for c in candidates:
        if (c / 'paper.yaml').is_file():
            return c
    raise FileNotFoundError("cannot find rfnn_control's config/paper.yaml; set RFNN_CONFIG_DIR")


def _plain(value):
    """Return an rclpy parameter value as plain Python (arrays as lists)."""
    if isinstance(value, (array.array, tuple)):
        return list(value)
    return value


def descriptor(node_name: str, name: str, read_only: bool | None = None) -> ParameterDescriptor:
    """
    Return the ROS descriptor of one schema parameter.

    ROS ranges are closed and apply to scalars only, so an open bound such as
    (0, inf) is given as [0, inf] and arrays get no range: the exact check
    stays in the validation of ``declare_parameters`` and is spelled out in
    ``additional_constraints``.

    Parameters
    ----------
    node_name : str
        One of ``core.params.NODES``.
    name : str
        A parameter of ``SCHEMAS[node_name]``.
    read_only : bool, optional
        Override the schema's ``read_only`` (None: the schema's).

    Returns
    -------
    rcl_interfaces.msg.ParameterDescriptor

    """
    spec = P.SCHEMAS[node_name][name]
    unit = f' Unit: {spec.unit}.' if spec.unit else ''
    rules = '; '.join(c.rule for c in P.cross_checks(node_name, name))
    d = ParameterDescriptor(
        name=name, type=_TYPES[spec.kind], description=spec.description + unit,
        additional_constraints=spec.describe() + (f'; {rules}' if rules else ''),
        read_only=spec.read_only if read_only is None else read_only)
    finite_bound = math.isfinite(spec.low) or math.isfinite(spec.high)
    if spec.kind == 'float' and finite_bound:
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    elif spec.kind == 'int':
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                        step=1)]
    return d


def _ros_value(spec: P.Spec, value):
    """Return ``value`` in the ROS type of ``spec`` (YAML may give an int for a float)."""
    if spec.kind == 'float' and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if spec.kind == 'floats' and isinstance(value, (list, tuple, array.array)) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value):
        return [float(v) for v in value]
    return value


# seconds a node waits for a /parameter_events subscriber before declaring (run_node's
# --recorder-wait: the recorder then has every declaration); 0 = no wait
EVENT_READER_WAIT = [0.0]


def _await_event_reader(node):
    """Wait (bounded by EVENT_READER_WAIT) until /parameter_events has a subscriber."""
    end = time.monotonic() + EVENT_READER_WAIT[0]
    while node.count_subscribers(PARAMETER_EVENTS) < 1 and time.monotonic() < end:
        time.sleep(0.01)


def declare_parameters(node, node_name: str, live: tuple | None = None,
                       on_change=None) -> dict:
    """
    Declare exactly SCHEMAS[node_name], validate them, keep validating every change.

    Defaults are config/paper.yaml's values (overridden by --params-file / -p);
    an int where a float is expected is taken as that float, at start-up and
    on later changes. Each parameter gets :func:`descriptor`'s descriptor, so
    rclpy refuses a read-only or out-of-range scalar itself; the callback then
    applies the exact schema check and the cross-parameter rules.

    Parameters
    ----------
    node : rclpy.node.Node
        The node (a lifecycle node too) to declare on.
    node_name : str
        Its schema, one of ``core.params.NODES``.
    live : tuple of str, optional
        The names a running node applies (not read-only); default: the
        schema's, ``core.params.live_parameters(node_name)``.
    on_change : callable, optional
        Called with the validated ``{name: value}`` after an accepted change.

    Returns
    -------
    dict
        The validated parameters at start-up.

    Raises
    ------
    core.params.ParameterError
        At start-up, naming the bad parameter and value.

    """
    _await_event_reader(node)
    defaults = P.load_config(config_dir() / 'paper.yaml')[node_name]
    schema = P.SCHEMAS[node_name]
    live = P.live_parameters(node_name) if live is None else tuple(live)
    # declared untyped first: a params file's `L1: 1` must load as 1.0
    for name in schema:
        node.declare_parameter(name, defaults[name], ParameterDescriptor(dynamic_typing=True))
    values = {name: _plain(node.get_parameter(name).value) for name in schema}
    current = P.validate(node_name, values)
    for name, spec in schema.items():
        value = Parameter(name, value=_ros_value(spec, current[name])).get_parameter_value()
        node.set_descriptor(name, descriptor(node_name, name, name not in live), value)
    state = {'params': current}

    def coerce(changes):
        return [Parameter(p.name, value=_ros_value(schema[p.name], _plain(p.value)))
                if p.name in schema and p.type_ in (Parameter.Type.INTEGER,
                                                    Parameter.Type.INTEGER_ARRAY)
                else p for p in changes]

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

    node.add_pre_set_parameters_callback(coerce)
    node.add_on_set_parameters_callback(callback)
    return current
