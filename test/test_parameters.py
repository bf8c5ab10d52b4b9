"""
Parameters that explain themselves: schema, cross-parameter rules, generated docs, ROS.

A separate client node asks the running nodes through the standard parameter
services (what ``ros2 param describe`` and ``ros2 param set`` call) and gets
descriptions, units, ranges and read-only flags; rclpy itself refuses a
read-only parameter and an out-of-range scalar.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.msg import ParameterType  # noqa: E402
from rcl_interfaces.srv import DescribeParameters, SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rfnn_control.core import params as P  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from rfnn_control.ros.plant_node import PlantNode  # noqa: E402
from rfnn_control.ros.trajectory_node import TrajectoryNode  # noqa: E402
from rfnn_control.tools import cli, paramdoc  # noqa: E402

# the plant's parameters a running plant applies (docs/nodes.md)
PLANT_LIVE = ('real_time_factor', 'command_timeout', 'watchdog_timeout', 'hold_timeout',
              'max_catch_up', 'safe_command')


# -- the schema ----------------------------------------------------------------------
def test_every_parameter_has_a_description_a_unit_and_a_range():
    for node, schema in P.SCHEMAS.items():
        for name, spec in schema.items():
            assert spec.description.endswith('.') and len(spec.description) > 15, (node, name)
            assert isinstance(spec.unit, str) and isinstance(spec.read_only, bool)
            if spec.kind in ('float', 'floats', 'int'):
                assert spec.range_text()[0] in '([' and spec.range_text()[-1] in ')]'
            if spec.kind == 'str':
                assert spec.choices, (node, name)


def test_live_parameters_come_from_the_schema():
    assert set(PLANT_LIVE) <= set(P.live_parameters('plant_node'))
    assert P.SCHEMAS['plant_node']['m1'].read_only
    assert P.live_parameters('controller_node') == ()
    assert P.live_parameters('trajectory_node') == ()


def test_open_and_closed_ranges_are_written_as_they_are_checked():
    pos = P.SCHEMAS['plant_node']['m1']
    assert pos.range_text() == '(0, inf)'
    with pytest.raises(P.ParameterError, match=r"'m1' = 0\.0 .*\(0, inf\)"):
        P.check('plant_node', 'm1', 0.0)
    assert P.SCHEMAS['plant_node']['a'].range_text() == '[0, 1]'
    assert P.check('plant_node', 'a', [0, 1]) == [0.0, 1.0]
    assert P.SCHEMAS['plant_node']['substeps'].range_text() == '[1, 1000]'


def test_numpy_scalars_validate_as_the_python_values_they_hold():
    """A study's draws and SimResult's arrays give numpy scalars: np.True_ is no bool."""
    np = pytest.importorskip('numpy')
    base = P.load_config()
    plant = P.validate('plant_node', {**base['plant_node'], 'lockstep': np.True_,
                                      'command_delay_steps': np.int64(2),
                                      'dt': np.float32(0.001)})
    assert plant['lockstep'] is True and plant['command_delay_steps'] == 2
    assert type(plant['command_delay_steps']) is int and type(plant['dt']) is float
    ctrl = P.validate('controller_node', {**base['controller_node'], 'seed': np.uint16(7),
                                          'Lambda1': np.array([400.0, 300.0])})
    assert ctrl['seed'] == 7 and ctrl['Lambda1'] == [400.0, 300.0]
    for bad in ({'dt': np.True_}, {'command_delay_steps': np.float64(2.0)},
                {'lockstep': np.int64(1)}):
        with pytest.raises(P.ParameterError, match=next(iter(bad))):
            P.validate('plant_node', {**base['plant_node'], **bad})


# -- rules between parameters --------------------------------------------------------
@pytest.mark.parametrize('safe', ([0.0, 60.0], [-60.0, 0.0]))
def test_safe_command_beyond_effort_limit_names_both_parameters(safe):
    over = {'plant_node': {'effort_limit': 50.0, 'safe_command': safe}}
    with pytest.raises(P.ParameterError) as exc:
        P.load_config(overrides=over)
    msg = str(exc.value)
    assert "'safe_command'" in msg and "'effort_limit'" in msg, msg
    assert str(safe) in msg and '50.0' in msg, msg


def test_safe_command_at_the_effort_limit_is_accepted():
    cfg = P.load_config(overrides={'plant_node': {'effort_limit': 50.0,
                                                  'safe_command': [50.0, -50.0]}})
    assert cfg['plant_node']['safe_command'] == [50.0, -50.0]


def test_coulomb_above_stiction_is_refused_with_both_values():
    with pytest.raises(P.ParameterError, match=r"'Tc' = \[30\.0, 17\.6\].*'Ts' = \[25\.1"):
        P.load_config(overrides={'plant_node': {'Tc': [30.0, 17.6]}})


# -- generated docs ------------------------------------------------------------------
def test_a_parameter_file_parsed_once_is_still_read_afresh_and_handed_out_as_a_copy(tmp_path):
    """``load_yaml`` keeps each file's parse: an edit is seen, a caller's change is not."""
    f = tmp_path / 'p.yaml'
    f.write_text('plant_node: {ros__parameters: {dt: 0.001}}\n')
    first = P.load_yaml(f)
    first['plant_node']['ros__parameters']['dt'] = 5.0      # the caller's own copy
    assert P.load_yaml(f) == {'plant_node': {'ros__parameters': {'dt': 0.001}}}
    f.write_text('plant_node: {ros__parameters: {dt: 0.002}}\n')   # same size, new text
    assert P.load_yaml(f)['plant_node']['ros__parameters']['dt'] == 0.002
    f.write_text('')
    assert P.load_yaml(f) == {}
    f.write_text('plant_node: [unclosed\n')
    with pytest.raises(Exception, match='p.yaml'):                  # the error names the file
        P.load_yaml(f)
    for i in range(70):                                             # the cache stays bounded
        f.write_text(f'x: {i}\n')
        assert P.load_yaml(f) == {'x': i}
    assert len(P._PARSED) <= 64


def test_checked_in_parameter_docs_equal_the_generated_text():
    have = paramdoc.DOC.read_text(encoding='utf-8')
    assert have == paramdoc.markdown(), (
        f'docs/parameters.md is stale: regenerate it with `{paramdoc.COMMAND}`')


def test_generated_docs_list_every_parameter_with_its_default_and_unit():
    text = paramdoc.markdown()
    defaults = P.load_config()
    for node, schema in P.SCHEMAS.items():
        section = text.split(f'## {node}\n')[1].split('\n## ')[0]
        for name, spec in schema.items():
            row = next(r for r in section.splitlines() if r.startswith(f'| `{name}` |'))
            cells = [c.strip() for c in row.strip('|').split(' | ')]
            assert cells[1] == spec.type_text() and cells[3] == (spec.unit or '-'), row
            assert cells[5] == ('read-only' if spec.read_only else '**live**'), row
            if spec.kind == 'float':
                assert float(cells[2].strip('`')) == defaults[node][name], row
    assert '`m1` | double | `3.5` | kg | (0, inf) | read-only' in text


def test_params_command_checks_a_file(tmp_path, capsys):
    good = tmp_path / 'parameters.md'
    assert cli.main(['params', '--out', str(good)]) == 0
    assert cli.main(['params', '--check', str(good)]) == 0
    good.write_text(good.read_text(encoding='utf-8').replace('Table 1', 'Table 9'),
                    encoding='utf-8')
    assert cli.main(['params', '--check', str(good)]) == 1
    assert 'rfnn params --out docs/parameters.md' in capsys.readouterr().err


# -- the ROS side: a foreign client asks the running nodes ---------------------------
def _make(node_name, **kwargs):
    if node_name == 'plant_node':
        opts = SimpleNamespace(duration=None, wait_for=[], settle=0.1, progress=False)
        return PlantNode(opts, **kwargs)
    return {'controller_node': ControllerNode, 'trajectory_node': TrajectoryNode}[node_name](
        **kwargs)


class Client:
    """A separate node calling a node's parameter services, as ros2 param does."""

    def __init__(self, target):
        self.target = target
        self.node = rclpy.create_node('param_client')
        self.executor = SingleThreadedExecutor()
        for n in (self.node, target):
            self.executor.add_node(n)

    def call(self, srv_type, service, request):
        client = self.node.create_client(srv_type, f'/{self.target.get_name()}/{service}')
        assert client.wait_for_service(timeout_sec=10.0), service
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done(), f'{service}: no answer'
        return future.result()

    def describe(self, names):
        return self.call(DescribeParameters, 'describe_parameters',
                         DescribeParameters.Request(names=list(names))).descriptors

    def set_value(self, name, value):
        msg = Parameter(name, value=value).to_parameter_msg()
        return self.call(SetParameters, 'set_parameters',
                         SetParameters.Request(parameters=[msg])).results[0]

    def close(self):
        for n in (self.node, self.target):
            self.executor.remove_node(n)
            n.destroy_node()


@pytest.mark.parametrize('node_name', P.NODES)
def test_describe_parameters_gives_descriptions_units_and_ranges(ros, node_name):
    client = Client(_make(node_name))
    try:
        schema = P.SCHEMAS[node_name]
        got = dict(zip(schema, client.describe(schema)))
        for name, spec in schema.items():
            d = got[name]
            assert d.name == name and d.description.startswith(spec.description), name
            assert not spec.unit or d.description.endswith(f'Unit: {spec.unit}.'), name
            assert d.read_only == spec.read_only and not d.dynamic_typing, name
            assert spec.describe() in d.additional_constraints, name
            if spec.kind == 'float' and (math.isfinite(spec.low) or math.isfinite(spec.high)):
                (r,) = d.floating_point_range
                assert (r.from_value, r.to_value) == (spec.low, spec.high), name
                assert d.type == ParameterType.PARAMETER_DOUBLE
            if spec.kind == 'int':
                (r,) = d.integer_range
                assert (r.from_value, r.to_value) == (spec.low, spec.high), name
                assert d.type == ParameterType.PARAMETER_INTEGER
            if spec.kind == 'floats':
                assert d.type == ParameterType.PARAMETER_DOUBLE_ARRAY
                assert f'{spec.length} numbers' in d.additional_constraints
        if node_name == 'plant_node':
            assert 'effort_limit' in got['safe_command'].additional_constraints
    finally:
        client.close()


def test_out_of_range_value_is_rejected_by_rclpy_with_the_range(ros):
    client = Client(_make('plant_node'))
    try:
        res = client.set_value('real_time_factor', 500.0)
        assert not res.successful
        assert 'real_time_factor' in res.reason and 'Max: 100' in res.reason, res.reason
        res = client.set_value('max_catch_up', 0.5)
        assert not res.successful and 'Min: 1.0' in res.reason, res.reason
        assert client.target.get_parameter('real_time_factor').value == 0.0
        # an int for a float is that float (as ros2 param set 1 sends it)
        res = client.set_value('real_time_factor', 1)
        assert res.successful, res.reason
        assert client.target.get_parameter('real_time_factor').value == 1.0
        assert client.target.cfg['real_time_factor'] == 1.0   # what configure will use
    finally:
        client.close()


def test_open_bound_and_arrays_are_checked_by_the_node(ros):
    client = Client(_make('plant_node', parameter_overrides=[
        Parameter('effort_limit', value=50.0)]))
    try:
        res = client.set_value('hold_timeout', 0.0)    # in ROS's closed [0, inf], not in (0, inf)
        assert not res.successful and "'hold_timeout'" in res.reason and '(0, inf)' in res.reason
        res = client.set_value('safe_command', [0.0, 60.0])
        assert not res.successful, res.reason
        assert "'safe_command'" in res.reason and "'effort_limit' = 50.0" in res.reason
        res = client.set_value('safe_command', [0.0, 40.0])
        assert res.successful, res.reason
    finally:
        client.close()


@pytest.mark.parametrize('node_name,name,value', [
    ('plant_node', 'm1', 4.0), ('controller_node', 'Lambda1', [400.0, 400.0]),
    ('trajectory_node', 'horizon', 50)])
def test_start_up_parameters_are_read_only(ros, node_name, name, value):
    client = Client(_make(node_name))
    try:
        before = client.target.get_parameter(name).value
        res = client.set_value(name, value)
        assert not res.successful and 'read-only' in res.reason and name in res.reason
        assert client.target.get_parameter(name).value == before
    finally:
        client.close()


def test_a_params_file_with_ints_for_floats_still_loads(ros, tmp_path):
    f = tmp_path / 'ints.yaml'
    f.write_text('trajectory_node:\n  ros__parameters:\n    L1: 1\n    circle_omega: 2\n'
                 '    line_end: [1, 1]\n', encoding='utf-8')
    node = TrajectoryNode(cli_args=['--ros-args', '--params-file', str(f)])
    try:
        assert node.cfg['L1'] == 1.0 and node.cfg['circle_omega'] == 2.0
        assert node.get_parameter('L1').type_ == Parameter.Type.DOUBLE
        assert list(node.get_parameter('line_end').value) == [1.0, 1.0]
    finally:
        node.destroy_node()


def test_safe_command_beyond_effort_limit_stops_the_plant_at_start_up(ros):
    with pytest.raises(P.ParameterError, match="'safe_command'.*'effort_limit' = 50.0"):
        _make('plant_node', parameter_overrides=[Parameter('effort_limit', value=50.0),
                                                 Parameter('safe_command', value=[60.0, 0.0])])
