"""
The controller on a foreign ros2_control arm, every node a process of its own.

The arm is test/ros2_control_support.py's, not the project's plant: it
behaves like joint_state_broadcaster + a JointGroupEffortController (wall-clock
stamps, a gripper joint first and the arm's joints in another order,
best-effort states, commands in the effort controller's joint order, the last
one held), on the core's physics in real time. The project's controller and
trajectory nodes run as ``ros2 run`` starts them, with
config/ros2_control.yaml. The tests read what the arm recorded (every state it
sent, every command it got) and the nodes' logs; they poll process states and
files, never a wall-clock window.

Measured here (2-core VM shared with other test runs, load 8-12; the arm and
the controller at SCHED_FIFO 70): the arm sends ~996 of its 1000 states a
second, the controller answers nearly all of them and the arm tracks the
circle to 3e-6..2e-5 rad RMS per joint after the 1 s approach (docs/nodes.md
has the figures); the bound below is 3e-4 rad, 15x the worst of that.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rfnn_control.core import params as P  # noqa: E402
from rfnn_control.core.trajectories import make_reference  # noqa: E402
import ros2_control_support as R  # noqa: E402,I100

FILES = [R.CONFIG / 'ros2_control.yaml']
CTRL = P.load_config([R.CONFIG / 'paper.yaml', *FILES])['controller_node']
LIMITS, RATES = CTRL['effort_limits'], CTRL['effort_rate_limits']
REF = make_reference(P.load_config()['trajectory_node'])
TRACKING_BOUND = 3e-4      # rad RMS after the approach; measured 3e-6..2e-5 (module docstring)
APPROACH = 1.0             # s: config/ros2_control.yaml's approach_time
# SCHED_FIFO of the arm and the controller, as ros2_control_node's loop runs; above the 50
# of `rfnn sim` runs (other tests, other users of the host): a 1 kHz loop that shares its
# priority with them stalls for hundreds of ms on this 2-core host
RT_PRIORITY = 70


@pytest.fixture()
def env(ros_domain):
    e = dict(os.environ)
    e['ROS_DOMAIN_ID'] = str(ros_domain)      # the allocator's: apart from every other test
    e['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    e.pop('ROS_LOCALHOST_ONLY', None)
    return e


class Run:
    """The trajectory node, the controller and the foreign arm of one test (and a recorder)."""

    def __init__(self, tmp, env, arm, params=None, ros_extra=(), record=False):
        self.tmp, self.procs = tmp, {}
        wait = []
        if record:
            # the recorder first, its subscriptions up before any node declares a parameter
            self.bag = tmp / 'bag'
            self.procs['recorder_node'] = R.recorder_process(
                self.bag, tmp / 'recorder_ready', RT_PRIORITY - 1, tmp / 'recorder.log', env)
            R.wait_until(lambda: (tmp / 'recorder_ready').exists(), 120,
                         'the recorder to subscribe', list(self.procs.items()))
            wait = ['--recorder-wait', '60']
        self.procs['trajectory_node'] = R.node_process(
            'trajectory_node', FILES, extra=wait, log=tmp / 'trajectory.log', env=env,
            ros_extra=ros_extra)
        self.procs['controller_node'] = R.node_process(
            'controller_node', FILES, {'command_joints': ['joint2', 'joint1'], **(params or {})},
            extra=['--autostart', '--realtime-priority', str(RT_PRIORITY), *wait],
            log=tmp / 'controller.log', env=env, ros_extra=ros_extra)
        arm = {'command_joints': 'joint2,joint1', 'realtime_priority': RT_PRIORITY, **arm}
        self.procs['arm'] = R.arm_process(tmp / 'arm.npz', log=tmp / 'arm.log', env=env, **arm)

    def finish(self, timeout=240.0):
        """Wait for the arm to end; stop the nodes; return the arm's record."""
        try:
            R.wait_until(lambda: self.procs['arm'].poll() is not None, timeout, 'the arm to end',
                         [('controller_node', self.procs['controller_node'])])
            assert self.procs['arm'].returncode == 0, self.log('arm')
            # the recorder last: it gets every message the nodes send as they stop
            self.codes = {n: R.stop(p) for n, p in self.procs.items() if n != 'recorder_node'}
            if 'recorder_node' in self.procs:
                self.codes['recorder_node'] = R.stop(self.procs['recorder_node'], 60)
        finally:
            for p in self.procs.values():
                R.stop(p, 5)
        d = np.load(self.tmp / 'arm.npz')
        return d['rows'], d['cmds'], float(d['first_cmd'])

    def log(self, name):
        return (self.tmp / f'{name}.log').read_text()


def _tracking(rows, first_cmd, after, search=(-0.5, 0.01)):
    """
    Return the RMS error per joint from ``after`` s past ``first_cmd``, and t0.

    ``first_cmd`` is in s of the arm's monotonic clock from ``rows``' first state;
    t0 is searched among the stamps ``search`` s around it.

    The reference starts at the controller's first state (its stamp t0), which the
    arm does not know: t0 is the arm's stamp that fits its own track best, searched
    over the states sent around the first command (independent of the controller).
    """
    ns, mono, q = rows[:, 0], rows[:, 1] - rows[0, 1], rows[:, 2:4]
    sel = mono > first_cmd + after
    cands = ns[(mono > first_cmd + search[0]) & (mono <= first_cmd + search[1])]

    def rms(t0, stride=1):
        t = (ns[sel][::stride] - t0) * 1e-9
        qd = np.array([REF.sample(x).q for x in t])
        return np.sqrt(((qd - q[sel][::stride]) ** 2).mean(axis=0))

    t0 = min(cands, key=lambda c: rms(c, 25).sum())
    return rms(t0), t0


def _commands(cmds):
    """Return the commands the arm received as [joint1, joint2] (it takes joint2 first)."""
    return cmds[:, [2, 1]]


def _soft_start_and_limits(cmds):
    """Check the first command is small and none steps faster than the rate limit allows."""
    tau = _commands(cmds)
    assert np.abs(tau[0]).max() < 5.0, tau[:5]
    assert np.all(np.abs(tau[:, 0]) <= LIMITS[0]) and np.all(np.abs(tau[:, 1]) <= LIMITS[1])
    # between two arrivals the controller's states are at most that far apart, plus the
    # transport's jitter (5 ms); the safe command at the end is no law command
    dt = np.diff(cmds[:-1, 0]) + 5e-3
    steps = np.abs(np.diff(tau[:-1], axis=0))
    assert np.all(steps <= np.asarray(RATES) * dt[:, None]), steps.max(axis=0)
    return tau


def test_tracks_the_circle_on_a_foreign_ros2_control_arm_and_stops_safely(tmp_path, env):
    """
    Wall stamps, a gripper joint, another order, best effort, the last command held.

    Then the arm stops sending states (the broadcaster died): the controller sends
    the safe command and goes inactive (stale state). The run is recorded, and
    ``rfnn analyze`` finds in the bag what the arm itself recorded
    (:func:`_analysis_agrees_with_the_arm`).
    """
    run = Run(tmp_path, env, {'rate': 1000, 'names': 'gripper_joint,joint2,joint1',
                              'best_effort': True, 'stop_after': 7.0, 'duration': 8.0},
              record=True)
    rows, cmds, first = run.finish()
    assert len(cmds) > 2000, run.log('controller')
    # torques inside the limits, the first small and no step (the approach, the rate limit)
    tau = _soft_start_and_limits(cmds)
    err, _ = _tracking(rows[rows[:, 1] - rows[0, 1] < first + 7.0], first, APPROACH + 0.5)
    assert np.all(err < TRACKING_BOUND), err
    # the arm went silent: the safe command (0, 0), once, is the last the arm got
    ctrl = run.log('controller')
    assert 'fault (stale_state)' in ctrl and 'going inactive' in ctrl, ctrl[-3000:]
    assert tuple(tau[-1]) == (0.0, 0.0)
    assert ctrl.count('fault (') == 1
    assert run.codes['controller_node'] == 0 and run.codes['trajectory_node'] == 0
    print(f'tracking RMS after {APPROACH + 0.5:g} s: {err[0]:.2e}, {err[1]:.2e} rad; '
          f'{len(rows) / (rows[-1, 1] - rows[0, 1]):.0f} states/s, {len(tau)} commands')
    assert run.codes['recorder_node'] == 0, run.log('recorder')
    _analysis_agrees_with_the_arm(run, rows, cmds, tmp_path / 'analysis')


def _arm_error_at(rows, t0, q1, q2):
    """Return the arm's own error (the reference at its stamp - t0) at the states with q1, q2."""
    stamp_of = {(a, b): ns for ns, a, b in zip(rows[:, 0], rows[:, 2], rows[:, 3])}
    ns = [stamp_of.get((a, b)) for a, b in zip(q1.tolist(), q2.tolist())]
    assert None not in ns, f'{ns.count(None)} state(s) in the bag the arm never sent'
    qd = np.array([REF.sample((x - t0) * 1e-9).q for x in ns])
    return qd - np.column_stack([q1, q2])


def _analysis_agrees_with_the_arm(run, rows, cmds, out):
    """
    Check what ``rfnn analyze`` finds in the bag of a clock-mode run against the arm's record.

    The bag has wall-clock stamps, the joints among a gripper's in another
    order, the commands in the effort controller's order (joint2, joint1) and
    a period that is the arm's, not dt: the time base is the controller's
    reference time (docs/analysis.md, "Recordings of an arm on its own clock").
    """
    from rfnn_control.analysis.report import analyze_recording
    from rfnn_control.bag.reader import read_bag

    rec = read_bag(run.bag)
    m = analyze_recording(rec, out, transient=APPROACH + 0.5)
    clock = m['timing']['clock']
    assert clock['reference_time_from'] == 't_ref' and clock['restarts'] == 0, clock
    # state for state, the error the arm's own record gives (each row's state found by its
    # q; the reference at its stamp minus the controller's t0): a row that paired one
    # state's q with another's reference time would be off by q̇·Δt; the rest is the
    # reference's interpolation between its 1 ms points
    d, t = rec.data, rec.data['t']
    rows_after = (t >= APPROACH + 0.5 - 1e-9) & np.isfinite(d['q_1']) & np.isfinite(d['qref_1'])
    q1, q2 = d['q_1'][rows_after], d['q_2'][rows_after]
    mine = _arm_error_at(rows, clock['runs'][0]['t0_ns'], q1, q2)
    theirs = np.column_stack([d['qref_1'][rows_after] - q1, d['qref_2'][rows_after] - q2])
    assert rows_after.sum() > 4000 and np.abs(theirs - mine).max() < 1e-7, \
        np.abs(theirs - mine).max(axis=0)
    got = [m['tracking'][f'joint{j}']['rms_after_transient'] for j in (1, 2)]
    mine = np.sqrt((mine ** 2).mean(axis=0))
    assert np.allclose(got, mine, rtol=0.01), (got, mine)
    # ... and on every answered state after the approach, exactly the controller's own y1
    after = (t >= APPROACH) & np.isfinite(d['y1_1']) & np.isfinite(d['q_1'])
    same = d['qref_1'][after] - d['q_1'][after] == d['y1_1'][after]
    assert after.sum() > 4000 and same.mean() > 0.99, (after.sum(), same.mean())
    # the commands in joint order, inside the limits; the bag has (nearly) all the arm got
    peak = [m['effort']['commanded'][f'joint{j}']['peak'] for j in (1, 2)]
    assert peak[0] <= LIMITS[0] and peak[1] <= LIMITS[1] and peak[0] > 50.0, peak
    n_cmd = m['timing']['commands']['count']
    assert 0.95 * len(cmds) <= n_cmd <= len(cmds), (n_cmd, len(cmds))
    # the arm's timing: ~1 ms, the controller answering nearly every state
    period = clock['state_period']
    assert 0.9 < period['median_ms'] < 1.1 and clock['answered']['share'] > 0.9, clock
    assert clock['turnaround_us']['median'] > 0
    # the fault, as the controller's /diagnostics said it
    faults = m['timing']['controller']['faults']
    assert [f['kind'] for f in faults] == ['stale_state'], faults
    assert 6.0 < faults[0]['t_s'] < 9.0, faults
    print(f'analysis: RMS {got[0]:.2e}, {got[1]:.2e} rad (the arm at the same states '
          f"{mine[0]:.2e}, {mine[1]:.2e}); period {period['median_ms']:.4f} ms "
          f"(jitter {period['jitter_std_us']:.0f} us std), answered "
          f"{clock['answered']['share']:.3f}, turnaround "
          f"{clock['turnaround_us']['median']:.0f} us")


def test_sim_time_from_37_s_starts_smoothly_off_the_reference_and_survives_a_reset(
        tmp_path, env):
    """
    A Gazebo-like arm: /clock from 37.2 s, the arm 0.05 rad off the circle's start.

    The reference starts at the controller's first state, from where the arm is
    (no torque step); the simulation is then reset (its clock and the arm go back
    to the start): the controller restarts the reference from there and tracks on.
    """
    sim = ['-p', 'use_sim_time:=true']
    run = Run(tmp_path, env, {'sim_start': 37.2, 'q_offset': (0.05, 0.0), 'reset_after': 4.0,
                              'duration': 8.0}, ros_extra=sim, record=True)
    rows, cmds, first = run.finish()
    _soft_start_and_limits(cmds)
    ctrl = run.log('controller')
    assert ctrl.count("the controller's clock went back") == 1, ctrl[-3000:]
    assert 'fault (' not in ctrl, ctrl[-3000:]
    # after the reset: tracking again, the reference started anew from the arm
    ns = rows[:, 0]
    back = int(np.flatnonzero(np.diff(ns) < 0)[0]) + 1
    # the controller sees its clock go back when its sim time does (rclpy takes its
    # /clock at 20 Hz here): the reference restarts 0.05-0.3 s after the arm's reset
    err, t0 = _tracking(rows[back:], 0.0, APPROACH + 1.0, search=(0.0, 1.0))
    print(f'after the reset: restart {(t0 - rows[back, 0]) * 1e-9:.3f} s in, tracking RMS '
          f'{err[0]:.2e}, {err[1]:.2e} rad')
    assert np.all(err < TRACKING_BOUND), err
    assert run.codes['controller_node'] == 0
    # the recording: two runs of the reference, each state at its own run's time
    from rfnn_control.bag.reader import read_bag
    rec = read_bag(run.bag)
    assert rec.clock['restarts'] == 1 and rec.clock['resets_of_the_stamps'] == 1, rec.clock
    d = rec.data
    steady = (d['t_ref'] >= APPROACH) & np.isfinite(d['q_1'])
    same = d['qref_1'][steady] - d['q_1'][steady] == d['y1_1'][steady]
    assert steady.sum() > 4000 and same.mean() > 0.99, (steady.sum(), same.mean())
    assert np.all(np.diff(d['t']) > 0)             # one axis through the reset


@pytest.mark.parametrize('order', [('plant_node', 'trajectory_node', 'controller_node'),
                                   ('controller_node', 'plant_node', 'trajectory_node')])
def test_hand_started_free_running_nodes_run_in_any_start_order(tmp_path, env, order):
    """
    The project's own nodes, free-running (config/realtime.yaml), started by hand.

    Each starts once the one before is up (its log says so): a plant started first
    waits for a controller and a trajectory node (its /clock), then re-sends state 0
    until the controller answers it; the run completes.
    """
    realtime = [R.CONFIG / 'realtime.yaml']
    opts = {'plant_node': ['--autostart', '--duration', '1.0'],
            'controller_node': ['--autostart'], 'trajectory_node': []}
    ready = {'plant_node': 'configured:', 'controller_node': 'active: answering',
             'trajectory_node': 'points per chunk'}
    procs = {}
    try:
        for name in order:
            log = tmp_path / f'{name}.log'
            procs[name] = R.node_process(name, realtime, extra=opts[name], log=log, env=env)
            R.wait_until(lambda: ready[name] in log.read_text(), 120, f'{name} to be up',
                         list(procs.items()))
        plant = procs['plant_node']
        R.wait_until(lambda: plant.poll() is not None, 120, 'the plant to finish',
                     [(n, p) for n, p in procs.items() if n != 'plant_node'])
        text = (tmp_path / 'plant_node.log').read_text()
        assert plant.returncode == 0, text[-3000:]
        assert 'done: 1000 steps' in text, text[-3000:]
    finally:
        for p in procs.values():
            R.stop(p, 10)
