"""The layers' import rules (docs/architecture.md), read from every module's source with ast."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / 'rfnn_control'
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'rcl_lifecycle', 'rosidl_runtime_py', 'rosidl_parser',
                'builtin_interfaces', 'rosbag2_py', 'launch', 'launch_ros', 'ament_index_python'}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def imports(path: Path):
    """Every module ``path`` imports, anywhere in it (functions too), as absolute names."""
    name = module_name(path)
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            yield mod
            yield from (f'{mod}.{a.name}' for a in node.names)   # from pkg import submodule


def is_ros(mod: str) -> bool:
    top = mod.split('.')[0]
    return top in ROS_PACKAGES or top.endswith('_msgs') or top.endswith('_srvs')


def in_layer(mod: str, *layers) -> bool:
    return any(mod == f'rfnn_control.{la}' or mod.startswith(f'rfnn_control.{la}.')
               for la in layers)


MODULES = sorted(PACKAGE.rglob('*.py'))


def violations(selected, forbidden):
    out = []
    for path in MODULES:
        name = module_name(path)
        if selected(name):
            out += [f'{name} imports {m}' for m in set(imports(path)) if forbidden(m)]
    return sorted(out)


def test_the_package_has_the_layers_the_rules_speak_of():
    names = {module_name(p) for p in MODULES}
    for layer in ('core', 'bag', 'analysis', 'ros', 'tools'):
        assert f'rfnn_control.{layer}' in names
    assert 'rfnn_control.interfaces' in names and 'rfnn_control.core.plant' in names


def test_the_core_never_imports_ros_or_a_higher_layer():
    assert violations(lambda n: in_layer(n, 'core'),
                      lambda m: is_ros(m) or in_layer(m, 'ros', 'bag', 'analysis', 'tools')) == []


@pytest.mark.parametrize('layer', ['bag', 'analysis'])
def test_bag_and_analysis_never_import_ros_the_nodes_or_the_tools(layer):
    assert violations(lambda n: in_layer(n, layer),
                      lambda m: is_ros(m) or in_layer(m, 'ros', 'tools')) == []


def test_bag_does_not_import_the_analysis_above_it():
    assert violations(lambda n: in_layer(n, 'bag'), lambda m: in_layer(m, 'analysis')) == []


def test_the_contract_imports_nothing_from_the_package():
    assert violations(lambda n: n == 'rfnn_control.interfaces',
                      lambda m: m.startswith('rfnn_control')) == []


def test_the_plant_node_s_logic_needs_no_rclpy():
    assert violations(lambda n: in_layer(n, 'ros.plant'), is_ros) == []


def test_nothing_below_the_tools_imports_them():
    assert violations(lambda n: not in_layer(n, 'tools'), lambda m: in_layer(m, 'tools')) == []


TOOL_GROUPS = ('sim', 'bench', 'study', 'experiments', 'tune')


def test_tools_is_grouped_by_job_with_a_short_top_level():
    top = [p.stem for p in (PACKAGE / 'tools').glob('*.py') if p.stem != '__init__']
    groups = {p.parent.name for p in (PACKAGE / 'tools').glob('*/__init__.py')}
    assert groups == set(TOOL_GROUPS) and len(top) <= 8, (sorted(groups), sorted(top))


@pytest.mark.parametrize('group', ['sim', 'study', 'experiments'])
def test_only_the_benchmarks_import_another_group_of_tools(group):
    others = [g for g in TOOL_GROUPS if g != group]
    assert violations(lambda n: in_layer(n, f'tools.{group}'),
                      lambda m: in_layer(m, *(f'tools.{g}' for g in others))) == []


def test_the_top_level_tools_import_no_group():
    top = {f'rfnn_control.tools.{p.stem}' for p in (PACKAGE / 'tools').glob('*.py')}
    assert violations(lambda n: n in top,
                      lambda m: in_layer(m, *(f'tools.{g}' for g in TOOL_GROUPS))) == []


def test_the_tuner_builds_on_the_study_engine_only():
    # rfnn tune's trials are study runs; nothing else of the tools
    others = [g for g in TOOL_GROUPS if g not in ('tune', 'study')]
    assert violations(lambda n: in_layer(n, 'tools.tune'),
                      lambda m: in_layer(m, *(f'tools.{g}' for g in others))) == []


@pytest.mark.parametrize('group', ['study', 'experiments', 'tune'])
def test_the_in_process_tools_never_import_ros(group):
    # rfnn reproduce and rfnn study run on a laptop without a ROS install
    assert violations(lambda n: in_layer(n, f'tools.{group}'),
                      lambda m: is_ros(m) or in_layer(m, 'ros')) == []


def test_the_checker_sees_a_forbidden_import(tmp_path):
    bad = tmp_path / 'rfnn_control' / 'core' / 'bad.py'
    bad.parent.mkdir(parents=True)
    bad.write_text('def f():\n    import rclpy\n    from ..ros import common\n')
    global PACKAGE
    saved, PACKAGE = PACKAGE, tmp_path / 'rfnn_control'
    try:
        found = set(imports(bad))
    finally:
        PACKAGE = saved
    assert 'rclpy' in found and 'rfnn_control.ros.common' in found


def test_the_controller_node_s_logic_needs_no_rclpy():
    assert violations(lambda n: in_layer(n, 'ros.controller'), is_ros) == []
