"""
What ``make mutation`` mutates, the tests that judge each module, and the known equivalents.

The one place the module list lives: a module moved by a refactor is retargeted by
editing its key here (one line). docs/testing.md reports the scores and every survivor.
"""
from dataclasses import dataclass


@dataclass(frozen=True)
class Target:
    """One mutated module: its fast, relevant tests (run in this order, -x) and the JIT."""

    tests: tuple
    nojit: bool = False     # the module is numba-compiled: mutants run with NUMBA_DISABLE_JIT=1


MODULES = {
    'rfnn_control/core/rfnn.py': Target(('test/test_rfnn.py', 'test/test_controllers.py'),
                                        nojit=True),
    'rfnn_control/core/estimators.py': Target(('test/test_estimators.py',
                                               'test/test_controllers.py'), nojit=True),
    'rfnn_control/core/deadzone.py': Target(('test/test_friction_deadzone.py',
                                             'test/test_controllers.py',
                                             'test/test_closed_loop.py')),
    'rfnn_control/core/friction.py': Target(('test/test_friction_deadzone.py',
                                             'test/test_estimators.py',
                                             'test/test_controllers.py'), nojit=True),
    'rfnn_control/core/controllers.py': Target(('test/test_controllers.py',
                                                'test/test_closed_loop.py',
                                                'test/test_fuzz_core.py')),
    'rfnn_control/core/baselines.py': Target(('test/test_baselines.py',)),
    'rfnn_control/core/conditions.py': Target(('test/test_conditions.py',)),
    'rfnn_control/interfaces.py': Target(('test/test_stamps.py', 'test/test_grid.py')),
    'rfnn_control/tools/study_spec.py': Target((
        'test/test_study_keys.py',
        'test/test_study.py::test_bad_specs_refused_before_any_run',
        'test/test_study.py::test_cross_field_rule_refused')),
    'rfnn_control/ros/plant/stepping.py': Target(('test/test_plant_logic.py',
                                                  'test/test_stop_reaction.py')),
    'rfnn_control/ros/plant/gate.py': Target(('test/test_plant_logic.py',)),
    'rfnn_control/ros/plant/stats.py': Target(('test/test_plant_logic.py',)),
}

# Operators left out, as regular expressions on cosmic-ray's operator names (why: docs/testing.md).
# Binary operators: each is replaced by its inverse only (+ -, * /, ** -> *, // and % -> /,
# | &, ^ -> |, << >>); the other replacements of a float expression raise TypeError
# (killed by any test reaching the line) or restate the inverse's verdict.
KEEP_BINARY = ('Add_Sub', 'Sub_Add', 'Mul_Div', 'Div_Mul', 'Pow_Mul', 'FloorDiv_Div', 'Mod_Div',
               'BitOr_BitAnd', 'BitAnd_BitOr', 'BitXor_BitOr', 'LShift_RShift', 'RShift_LShift')
# Comparisons: the boundary (< <=, > >=, == !=) and the negation (< >=, > <=) only.
KEEP_COMPARISON = ('Lt_LtE', 'LtE_Lt', 'Gt_GtE', 'GtE_Gt', 'Lt_GtE', 'GtE_Lt', 'Gt_LtE',
                   'LtE_Gt', 'Eq_NotEq', 'NotEq_Eq', 'Is_IsNot', 'IsNot_Is', 'In_NotIn',
                   'NotIn_In')
EXCLUDE_OPERATORS = (
    'core/ReplaceBinaryOperator_(?!(' + '|'.join(KEEP_BINARY) + ')$)',
    'core/ReplaceComparisonOperator_(?!(' + '|'.join(KEEP_COMPARISON) + ')$)',
    'core/ReplaceUnaryOperator_.*Invert',       # ~ of a float: TypeError
    'core/RemoveDecorator',                     # @njit off is the NUMBA_DISABLE_JIT run itself
)

# Surviving mutants judged equivalent: (module, operator, source line as written, reason).
# A survivor matching an entry is reported as equivalent; any other fails `make mutation`.
EQUIVALENT = ()
