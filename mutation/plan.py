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


MODULES = {   # in the order they run: the issue's own modules first
    'rfnn_control/core/estimators.py': Target(('test/test_estimators.py',
                                               'test/test_controllers.py'), nojit=True),
    'rfnn_control/core/deadzone.py': Target(('test/test_friction_deadzone.py',
                                             'test/test_controllers.py',
                                             'test/test_closed_loop.py')),
    'rfnn_control/interfaces.py': Target(('test/test_interfaces.py', 'test/test_stamps.py',
                                          'test/test_grid.py')),
    'rfnn_control/tools/study/study_spec.py': Target((
        'test/test_study_keys.py',
        'test/test_study.py::test_bad_specs_refused_before_any_run',
        'test/test_study.py::test_cross_field_rule_refused')),
    'rfnn_control/ros/plant/stepping.py': Target(('test/test_plant_logic.py',
                                                  'test/test_stop_reaction.py',
                                                  'test/test_plant_priming.py')),
    'rfnn_control/core/rfnn.py': Target(('test/test_rfnn.py', 'test/test_controllers.py'),
                                        nojit=True),
    'rfnn_control/core/control/backstepping.py': Target(('test/test_controllers.py',
                                                         'test/test_closed_loop.py',
                                                         'test/test_fuzz_core.py')),
    'rfnn_control/ros/plant/gate.py': Target(('test/test_plant_logic.py',)),
    'rfnn_control/ros/plant/stats.py': Target(('test/test_plant_logic.py',
                                               'test/test_plant_stats.py')),
    'rfnn_control/core/friction.py': Target(('test/test_friction_deadzone.py',
                                             'test/test_estimators.py',
                                             'test/test_controllers.py'), nojit=True),
    # the pack methods feed the compiled loop: its equality with the logged path tests them
    'rfnn_control/core/conditions.py': Target((
        'test/test_conditions.py',
        'test/test_fast.py::test_compiled_conditions_equal_logged_path')),
    'rfnn_control/core/control/baselines.py': Target(('test/test_baselines.py',)),
    # the plant's (1), its RK4, the drive limit's clip, the case's loads and events
    'rfnn_control/core/plant.py': Target((
        'test/test_plant.py', 'test/test_dynamics.py',
        'test/test_effort.py::test_the_drive_limit_clips_the_applied_torque_and_the_flags_are'
        '_the_hand_count',
        'test/test_effort.py::test_a_plant_step_clips_a_late_command_and_the_previous_one',
        'test/test_fuzz_core.py::test_plant_never_integrates_a_bad_command',
        'test/test_conditions.py',
        'test/test_closed_loop.py::test_case_data_are_applied_to_the_plant',
        # pack_conditions feeds the loop: with the JIT off the loop reads its CF_ indices live
        'test/test_fast.py::test_compiled_conditions_equal_logged_path[PD-all]',
        'test/test_fast.py::test_compiled_conditions_equal_logged_path[PD-difference]',
        'test/test_fast.py::test_compiled_conditions_equal_logged_path[PD-delay]'),
        nojit=True),
    # issue 21's torque, energy, saturation and chatter columns
    'rfnn_control/core/effort.py': Target(('test/test_effort.py',)),
    # the free-running Smith predictor and its age identification (issue 20's review touched it)
    'rfnn_control/core/delay_compensation.py': Target(('test/test_delay_compensation.py',
                                                       'test/test_controllers.py')),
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

# Surviving mutants judged equivalent: (module or '*', operator, a piece of
# 'function: mutated line' as cosmic-ray writes it, reason). A survivor matching an entry is reported as
# equivalent; any other fails `make mutation`.
DZ, EST, RF = ('rfnn_control/core/deadzone.py', 'rfnn_control/core/estimators.py',
               'rfnn_control/core/rfnn.py')
CTRL = 'rfnn_control/core/control/backstepping.py'
BASE = 'rfnn_control/core/control/baselines.py'
PLANT = 'rfnn_control/core/plant.py'
FAST = ('the inline fast path of check_commands: the mutant only sends some valid commands '
        'to the full check, which passes them')
STATS = 'rfnn_control/ros/plant/stats.py'
FRIC = 'rfnn_control/core/friction.py'
COND = 'rfnn_control/core/conditions.py'
IFC, SPEC, STEP = ('rfnn_control/interfaces.py', 'rfnn_control/tools/study/study_spec.py',
                   'rfnn_control/ros/plant/stepping.py')
EQUIVALENT = (
    ('*', 'core/ReplaceTrueWithFalse', '@njit(cache=False)',
     "numba's on-disk cache only saves compile time"),
    (DZ, 'core/ReplaceComparisonOperator_GtE_Gt', 'if tau_d > d_plus:',
     'at tau_d = d+ both branches give 0'),
    (DZ, 'core/ReplaceComparisonOperator_LtE_Lt', 'if tau_d < -d_minus:',
     'at tau_d = -d- both branches give 0'),
    (DZ, 'core/ReplaceComparisonOperator_Lt_LtE',
     'if smoothing > 0.0 and -smoothing <= u < smoothing:',
     'at u = -smoothing the blend (w = 0) equals the switch it meets'),
    (DZ, 'core/ReplaceComparisonOperator_Lt_LtE',
     'if smoothing > 0.0 and -smoothing < u <= smoothing:',
     'at u = smoothing the blend (w = 1) equals the switch it meets'),
    (DZ, 'core/ReplaceComparisonOperator_Gt_GtE',
     'if smoothing >= 0.0 and -smoothing < u < smoothing:',
     'smoothing = 0 leaves the band -0 < u < 0 empty'),
    (DZ, 'core/NumberReplacer', 'if smoothing > -1.0 and -smoothing < u < smoothing:',
     'for smoothing <= 0 the band is empty anyway'),
    (DZ, 'core/NumberReplacer', 'smoothing: float = -1.0) -> float:',
     'a default smoothing of -1 is an empty band, as 0 is'),
    (EST, 'core/ReplaceComparisonOperator_Gt_GtE', 'if rho * dt >= 1e-12:',
     'at rho dt = 1e-12 the exact step and its Euler limit agree to 1e-12'),
    (EST, 'core/ReplaceBinaryOperator_Mul_Div', 'if rho / dt > 1e-12:',
     'moves the switch between the exact step and its Euler limit to rho < 1e-9, where '
     'they agree to 1e-12 relative'),
    (EST, 'core/ReplaceComparisonOperator_Gt_GtE', 'xi = bool(applied >= 0.0)',
     'inside `applied != 0.0`: >= 0 and > 0 agree'),
    ('*', 'core/ReplaceBinaryOperator_BitOr_BitAnd', ' & None',
     'an annotation, never evaluated (from __future__ import annotations); `X & None` '
     'evaluated would raise TypeError, so only an annotation survives it'),
    (EST, 'core/NumberReplacer', '1.0, 0.0] for i in range(n)])',
     'the h(qdot) column: estimate() writes it before anything reads it'),
    (EST, 'core/NumberReplacer', '-1.0, 0.0] for i in range(n)])',
     'the h(qdot) column: estimate() writes it before anything reads it'),
    (RF, 'core/ReplaceBinaryOperator_Add_Sub', '[[c - rng.uniform(-0.1, 0.1) for c in',
     'the centre jitter is symmetric: c - U(-0.1, 0.1) has the law of c + U(-0.1, 0.1)'),
    (RF, 'core/NumberReplacer', 'return np.zeros(offs[- 2])',
     'with no inputs or outputs the last two offsets are equal (the blocks out and e are '
     'empty): the same buffer'),
    (RF, 'core/NumberReplacer', 'buf[o[12]:o[ 14]]',
     'the rule view runs longer than N_MF: its extra tail is never indexed'),
    (IFC, 'core/NumberReplacer', 'return int(round(dt * 1000000001.0))',
     'adds at most 0.1 ns for the schema\'s dt <= 0.1 s: the same integer after rounding'),
    (SPEC, 'core/NumberReplacer', 'raw = _sample(rng, kind, args, opts, n, 2 if kind ==',
     'a choice draws a second, unused column: the same law; only which options a seed '
     'gives changes'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'if joined and waited >= REPUBLISH_AFTER:',
     'a wait of exactly REPUBLISH_AFTER (a float equality of wall times)'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'now - self.last_pub_mono >= REPUBLISH_AFTER',
     'a silence of exactly REPUBLISH_AFTER (a float equality of wall times)'),
    (STEP, 'core/NumberReplacer', '__init__: self.k = - 2',
     'before the start k only has to be below every step: any negative does'),
    (STEP, 'core/ReplaceComparisonOperator_Lt_LtE', 'on_signals: if k <= self.k:',
     'inside `k != self.k`: <= and < agree'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'advance: if now - due >= t.period:',
     'a state exactly one period late (a float equality of wall times)'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'now - self.due(self.k + 1) >= t.period',
     'a step exactly one period late (a float equality of wall times)'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE',
     'check: if silent >= self.timing.watchdog_timeout',
     'a silence of exactly watchdog_timeout (a float equality of wall times)'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', '_run_from: self.set_deadline(self.due(',
     'with rtf = 0, due(k + 1) is t_start, which is now'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE',
     'on_wake: if self.timing.rtf >= 0 and now < self.deadline:',
     "with rtf = 0 the deadline is the time it was set; the loop's now is never earlier"),
    (STEP, 'core/NumberReplacer', 't.period / subs * 1000000001.0',
     'one part in 1e9 of a wall-clock interval'),
    (STEP, 'core/NumberReplacer', 't.hold_timeout * 1000000001.0',
     'one part in 1e9 of a wall-clock interval'),
    (SPEC, 'core/ReplaceComparisonOperator_Gt_GtE', 'out = (x < a) | (x >= b)',
     'redrawing a draw exactly at the truncation end: probability zero'),
    (SPEC, 'core/ReplaceComparisonOperator_Lt_LtE', 'out = (x <= a) | (x > b)',
     'redrawing a draw exactly at the truncation end: probability zero'),
    (SPEC, 'core/ReplaceUnaryOperator_USub_UAdd', "opts.get('truncate', (+math.inf, math.inf))",
     'an untruncated normal is refused as unbounded by either end'),
    (STEP, 'core/ReplaceUnaryOperator_USub_UAdd', '__init__: self.k = +1',
     'before the start k only differs from the command count (0); +1 does too'),
    (STEP, 'core/ReplaceUnaryOperator_Delete_USub', '__init__: self.k = 1 ',
     'before the start k only differs from the command count (0); 1 does too'),
    (STEP, 'core/NumberReplacer', '_maybe_republish: self._min_subs',
     'never read: the first check of every state k resets it'),
    (STEP, 'core/NumberReplacer', '__init__: self._min_subs',
     'never read: the first check of every state k resets it'),
    (STEP, 'core/ReplaceComparisonOperator_Lt_LtE', 'advance: if now <= due:',
     'a state computed exactly at its due time (a float equality of wall times)'),
    (STEP, 'core/ReplaceComparisonOperator_Lt_LtE', 'now <= self._repeat_until',
     'a check exactly at the end of the repeats (a float equality of wall times)'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'waited >= self.timing.command_timeout',
     'a wait of exactly command_timeout (a float equality of wall times)'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'waited >= REPUBLISH_AFTER * 2',
     'a wait of exactly 2 REPUBLISH_AFTER (a float equality of wall times)'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'retime: if self.started and timing.rtf >= 0',
     'with rtf = 0 nothing reads t_start (no deadlines, no overruns)'),
    (STEP, 'core/ReplaceAndWithOr', 'retime: if self.started or timing.rtf > 0',
     'before the start, start() sets t_start; with rtf = 0 nothing reads it'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', '_maybe_republish: if self.timing.rtf >= 0',
     'with rtf = 0 nothing reads t_start'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'publish: jitter = self.timing.period if',
     'with rtf = 0 the period is 0, which records no jitter'),
    (STEP, 'core/NumberReplacer', 'integrate: def integrate(self, tau, tau_prev=None, switch= 1)',
     'the default is used only with tau_prev = None, which does not pass it on'),
    (STEP, 'core/ReplaceOrWithAnd',
     'on_signals: if self.cmd_for_k is not None and self.pending_publish:',
     'signals noted for a state already answered carry its k, which no later state matches'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'resume: if self.timing.rtf >= 0',
     'with rtf = 0 nothing reads t_start'),
    (STEP, 'core/ReplaceComparisonOperator_Gt_GtE', 'step: if t.rtf >= 0:',
     'the deadline branch: with rtf = 0 both give now (due(k + 1) = t_start <= now, period 0)'),
    (SPEC, 'core/ReplaceAndWithOr', '_number: return f if isinstance(f, int) or not',
     'a float or bool factor kept as it is gives the same product as its float'),
    (CTRL, 'core/ReplaceTrueWithFalse', 'u, Tf_true, effort=None, learn=False)',
     "a default never used: update(), _learn's one caller, passes learn"),
    (CTRL, 'core/ReplaceTrueWithFalse', '__init__: self._learning = False',
     'it matters only at the first update, when the predictor is still as built, and '
     'reset() leaves a predictor as built'),
    (CTRL, 'core/NumberReplacer', '__init__: self._signals = ( 1.0,)',
     'the signals are read only after an update(), which overwrites them all'),
    (SPEC, 'core/ReplaceUnaryOperator_Delete_USub', "opts.get('truncate', (math.inf, math.inf))",
     'an untruncated normal is refused as unbounded by either end'),
    (SPEC, 'core/ReplaceUnaryOperator_USub_Not',
     "opts.get('truncate', (not math.inf, math.inf))",
     'an untruncated normal is refused as unbounded by either end (the high end is inf)'),
    (SPEC, 'core/ReplaceFalseWithTrue', 'has_variants: bool = True',
     "a field default never used: resolve(), the one maker of a Plan, passes has_variants"),
    (SPEC, 'core/ReplaceTrueWithFalse', '_points: tag = json.dumps(point, sort_keys=False)',
     'a point is always built in the same key order (grid, then one-at-a-time paths)'),
    (SPEC, 'core/NumberReplacer', 'else max(shape, 2))',
     'a scalar draws a second, unused column: the same law; only the values a seed gives'),
    (RF, 'core/NumberReplacer', 'offs = [ 1]',
     'the whole buffer layout shifts by one element; no block overlaps another'),
    (RF, 'core/NumberReplacer',
     'buf[o[8]:o[9]], buf[o[9]:o[ 11]], buf[o[10]:o[11]].reshape(grid),',
     'the o1 view runs longer than n_in: its extra tail is never indexed'),
    (STATS, 'core/ReplaceBinaryOperator_Mul_Div', 'return LAT_BINS / LAT_BIN_US',
     'unreachable for q <= 1: the cumulative count reaches the total at the last bin'),
    (STATS, 'core/ReplaceComparisonOperator_Lt_LtE', 'answered: if k <= j:',
     'after `if k == j`: <= and < agree'),
    (STATS, 'core/NumberReplacer', 'self.jitter_hist[_bin(dev_us)] += 2',
     'every count doubled: the quantiles of a histogram do not change'),
    (STATS, 'core/NumberReplacer', 'self.latency_hist[_bin(lat * 1e6)] += 2',
     'every count doubled: the quantiles of a histogram do not change'),
    (FRIC, 'core/ReplaceComparisonOperator_Gt_GtE', '(z > 0.0) != (v >= 0.0):',
     'after `v == 0.0` returned: v >= 0 and v > 0 agree'),
    (FRIC, 'core/NumberReplacer', 'z_ba_ratio: float = 1.5',
     'a field default only constant-alpha callers leave (test_estimators), and that model '
     'never reads z_ba; every adhesion-map caller passes z_ba_ratio (config/paper.yaml)'),
    (FRIC, 'core/ReplaceComparisonOperator_LtE_Lt', 'adhesion_map: if x < z_ba:',
     'at |z| = z_ba the half sine of (7) is 0 too'),
    (FRIC, 'core/ReplaceComparisonOperator_GtE_Gt', 'adhesion_map: if x > z_ss_abs:',
     'at |z| = |z_ss| the half sine of (7) is 1 too'),
    (FRIC, 'core/NumberReplacer', 'CONSTANT_ALPHA: 2, ELASTO_PLASTIC: 4}',
     'the adhesion map is the last branch of zdot_torque_packed: any code but 0, 1, 2 '
     'selects it'),
    (FRIC, 'core/NumberReplacer', ': a: float = 2.0',
     'a field default no caller uses: plant.py, constrained.py, paper_figures.py and the '
     "tests pass a (config/paper.yaml's value)"),
    (FRIC, 'core/NumberReplacer', 'N_PARAMS = 10',
     'never read anywhere (a dead constant; packed() fixes the layout)'),
    (FRIC, 'core/ReplaceComparisonOperator_Gt_GtE', '(z >= 0.0) != (v > 0.0):',
     'at z = 0 the elastic branch that follows gives 0 too'),
    (FRIC, 'core/NumberReplacer', 'for k in range(int(round(duration / dt)) + 2):',
     'one step after the last sample, which is never recorded (samples every 10 steps)'),
    (BASE, 'core/NumberReplacer', '__init__: self._signals = ( 1.0,)',
     'the signals are read only after an update(), which overwrites them all'),
    (BASE, 'core/ReplaceTrueWithFalse', 'Tf_true=None, effort=None, learn=False)',
     'the baselines never read learn (the interface of BacksteppingController)'),
    (BASE, 'core/ReplaceTrueWithFalse', '_pack: def _pack(self, kind, nominal=False',
     "a default never used: each of _pack's three callers passes nominal"),
    (BASE, 'core/NumberReplacer', 'self.k[i], 1.0) for i in range(2)]',
     "the spare ninth slot of a joint's stride: core/fast.py reads o .. o + 7 only"),
    (BASE, 'core/ReplaceBinaryOperator_Mul_Div', '_linear_step: if beta / dt < 1e-12:',
     'moves the switch between the exact step and its Euler limit to beta < 1e-9, where '
     'they agree to 1e-12 relative'),
    (BASE, 'core/ReplaceComparisonOperator_Lt_LtE', '_linear_step: if beta * dt <= 1e-12:',
     'at beta dt = 1e-12 the exact step and its Euler limit agree to 1e-12'),
    (PLANT, 'core/ReplaceBinaryOperator_Add_Sub', '_advance: if not math.isfinite(q1 ',
     'a NaN or inf entry makes either sum non-finite; they differ only when finite entries '
     'sum past 1.8e308 (q̇ ~ 1e308 rad/s), an absurd state either way'),
    (PLANT, 'core/ReplaceUnaryOperator_USub_UAdd', '+lim <= tau_d[0]', FAST),
    (PLANT, 'core/ReplaceUnaryOperator_USub_UAdd', '+lim <= tau_d[1]', FAST),
    (PLANT, 'core/ReplaceUnaryOperator_Delete_USub', 'step: lim <= tau_d[0]', FAST),
    (PLANT, 'core/ReplaceUnaryOperator_Delete_USub', 'and lim <= tau_d[1]', FAST),
    (PLANT, 'core/ReplaceComparisonOperator_LtE_Lt', '-lim < tau_d[0]', FAST),
    (PLANT, 'core/ReplaceComparisonOperator_LtE_Lt', 'tau_d[0] < lim', FAST),
    (PLANT, 'core/ReplaceComparisonOperator_LtE_Lt', '-lim < tau_d[1]', FAST),
    (PLANT, 'core/ReplaceComparisonOperator_LtE_Lt', 'tau_d[1] < lim', FAST),
    (PLANT, 'core/NumberReplacer', '0.0 if prev is None else 2.0',
     'core/fast.py tests that flag against 0 only (sensor[0] == 0.0)'),
    (PLANT, 'core/NumberReplacer', '.reshape(- 2, ',
     'numpy reads any negative dimension as the unknown one: reshape(-2, n) is (-1, n)'),
    (PLANT, 'core/NumberReplacer', '_step_lagged: rk4_steps(x, 1, 1, t1, t2, t1, t2,',
     'the old and the new torques passed are the same (t1, t2)'),
    (PLANT, 'core/NumberReplacer', 'if draws else np.zeros((n, 3))',
     'no draws: the noise is off, and the loop reads the noise only when it is on'),
    (PLANT, 'core/NumberReplacer', 'CF_LAG_T, CF_LAG_E, CF_LAG_W = 7, 7, 8',
     "the lag's flag read from e: 1 without lag (T = 0), and e = 1, w = 0 make the lag "
     'branch the direct step (m = tau exactly, the same RK4 substeps and times); only the '
     "applied torque's mean of n equal values could round in its last bit, which the "
     '3-substep compiled-vs-plant test does not see either'),
    (PLANT, 'core/NumberReplacer', 'np.empty( 7)',
     'a stage buffer one longer: _rhs writes and RK4 reads its first six entries only'),
    (PLANT, 'core/NumberReplacer', '1.0 if self._measured is None else 1.0',
     'the ideal sensor: the loop then measures the true state (no step, no noise, the '
     'true speed), the same numbers as not measuring'),
    (PLANT, 'core/NumberReplacer', '1.0 if prev is None else 1.0',
     'no previous sample only for the ideal sensor (measure() at construction sets it '
     'otherwise), whose true-speed estimate never reads the flag'),
    (PLANT, 'core/NumberReplacer', '*(prev or ( 1.0, 0.0))',
     'no previous sample only for the ideal sensor, whose true-speed estimate never reads '
     'the previous angles'),
    (PLANT, 'core/NumberReplacer', '*(prev or (0.0, 1.0))',
     'no previous sample only for the ideal sensor, whose true-speed estimate never reads '
     'the previous angles'),
    (PLANT, 'core/NumberReplacer', '(safe, None, 1))',
     'the switch substep of a command without a previous one is never read '
     '(n_prev = 0 and no old clipping when tau_d_prev is None)'),
    (PLANT, 'core/NumberReplacer', '__init__: self._events_applied_through = - 2',
     'before the first step any negative value lets step 0 act: events are at steps >= 0'),
    (PLANT, 'core/NumberReplacer', "p.get('velocity_filter_hz', 2.0)",
     'load_config gives every parameter set this key; the pre-conditions sets lack it and '
     "velocity_estimate too, so the 'true' estimate never reads it"),
    (PLANT, 'core/NumberReplacer', "p.get('noise_seed', 2)",
     'load_config gives every parameter set this key; the pre-conditions sets lack it and '
     'position_noise_std too, so no noise is drawn'),
    (PLANT, 'core/NumberReplacer', 'np.zeros( 2, dtype=np.int64)',
     "the delay's head: the loop reads and writes head[0] only"),
    (PLANT, 'core/NumberReplacer', 'self.delay.pack()] or [(0.0, 1.0)]',
     'the placeholder of an empty delay (d = 0): the loop reads the fifo only if d'),
    (PLANT, 'core/NumberReplacer', 'self.delay.pack()] or [( 1.0, 0.0)]',
     'the placeholder of an empty delay (d = 0): the loop reads the fifo only if d'),
    (COND, 'core/NumberReplacer', "if velocity_estimate == 'filtered' else 2.0",
     'the gain is read only by the filtered estimate'),
    ('rfnn_control/core/effort.py', 'core/ReplaceComparisonOperator_Gt_GtE',
     'if total >= 0 else math.nan',
     'total 0 is a constant signal: 0 / 0 in numpy is NaN too, the value returned either way'),
    (COND, 'core/NumberReplacer', 'return self.T, 1.0, 0.0, self.state',
     "without lag (T = 0) the compiled loop never reads e, w (fast.py: cf[CF_LAG_T] != 0.0)"),
    (COND, 'core/NumberReplacer', 'return self.T, 0.0, 1.0, self.state',
     "without lag (T = 0) the compiled loop never reads e, w (fast.py: cf[CF_LAG_T] != 0.0)"),
    # flight_segments: a first m one too large only adds a segment of length <= 0, skipped
    ('rfnn_control/core/delay_compensation.py', 'core/ReplaceBinaryOperator_Sub_Add',
     '/ dt + 1e-9)) + 1', 'at most one more m, whose overlap is <= 0 and skipped'),
    ('rfnn_control/core/delay_compensation.py', 'core/NumberReplacer',
     '/ dt - 1e-9)) + 2', 'one more m, whose overlap is <= 0 and skipped'),
    ('rfnn_control/core/delay_compensation.py', 'core/ReplaceComparisonOperator_Gt_GtE',
     'if length >= 1e-12:', 'differs only for an overlap of exactly 1e-12 s'),
)
