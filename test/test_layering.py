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


def import_graph(package=None) -> dict:
    """Return each module of the package -> the package's modules it imports (anywhere in it)."""
    paths = sorted((package or PACKAGE).rglob('*.py'))
    mods = {module_name(p): p for p in paths}
    return {n: {m for m in imports(p) if m in mods and m != n} for n, p in mods.items()}


def cycles(graph: dict) -> list:
    """Return the strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while not comp or comp[-1] != v:
                comp.append(stack.pop())
                on.discard(comp[-1])
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_two_modules_import_each_other_even_through_others():
    # a function-level import counts: it is a circle all the same (baselines <-> controllers was)
    assert cycles(import_graph()) == []


def test_the_cycle_finder_sees_a_circle_through_a_third_module(tmp_path):
    pkg = tmp_path / 'rfnn_control'
    (pkg / 'core').mkdir(parents=True)
    for name, body in (('__init__', ''), ('core/__init__', ''), ('core/a', 'from . import b\n'),
                       ('core/b', 'from .c import f\n'), ('core/d', 'from .a import g\n'),
                       ('core/c', 'def f():\n    from .a import g\n')):
        (pkg / f'{name}.py').write_text(body)
    global PACKAGE
    saved, PACKAGE = PACKAGE, pkg
    try:
        found = cycles(import_graph(pkg))
    finally:
        PACKAGE = saved
    assert found == [['rfnn_control.core.a', 'rfnn_control.core.b', 'rfnn_control.core.c']]


def test_the_controller_family_sits_below_the_loops_that_run_it():
    # core/control knows no simulator, compiled loop or system builder; the registry and
    # the protocol import nothing heavy, so core.params reads the names at no cost
    loops = ('core.simulation', 'core.fast', 'core.system')
    assert violations(lambda n: in_layer(n, 'core.control'), lambda m: in_layer(m, *loops)) == []
    light = ('rfnn_control.core.control.registry', 'rfnn_control.core.control.base',
             'rfnn_control.core.control')
    assert violations(lambda n: n in light,
                      lambda m: m.startswith('rfnn_control') or m == 'numba') == []


def controller_name_literals(paths, names) -> list:
    """Return every string constant spelling a controller name exactly, as 'path:line name'."""
    out = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
            if isinstance(node, ast.Constant) and node.value in names:
                out.append(f'{path.relative_to(path.parents[1])}:{node.lineno} {node.value}')
    return out


def test_controller_names_are_spelled_in_the_registry_only():
    from rfnn_control.core.control.registry import NAMES
    registry = PACKAGE / 'core' / 'control' / 'registry.py'
    found = controller_name_literals([p for p in MODULES if p != registry], set(NAMES))
    assert found == []
    # the registry itself spells each once
    assert len(controller_name_literals([registry], set(NAMES))) == len(NAMES)


def test_the_name_check_sees_a_spelled_name(tmp_path):
    bad = tmp_path / 'pkg' / 'mod.py'
    bad.parent.mkdir()
    bad.write_text("X = {'IDEAL': 1}\n\n\ndef f(c='PD'):\n    return c == 'RFNN_WDFO' or 'PD_x'\n")
    assert controller_name_literals([bad], {'IDEAL', 'PD', 'RFNN_WDFO'}) == [
        'pkg/mod.py:1 IDEAL', 'pkg/mod.py:4 PD', 'pkg/mod.py:5 RFNN_WDFO']
