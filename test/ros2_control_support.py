"""
A foreign arm for the tests: what joint_state_broadcaster + JointGroupEffortController show.

Not the project's plant node: a process of its own (``python
test/ros2_control_support.py --out run.npz ...``) that steps the core's
``ArmPlant`` (the physics only) on the wall clock, in real time whatever its
loop does, and behaves on the wire like a ros2_control arm:

- ``/joint_states`` once per period, stamped with its clock (wall, or its own
  sim time that it also publishes on ``/clock``), every joint of the robot in
  the order of its interfaces (``--names``: a gripper's joint too);
- at rest, brakes on, until the first command (then the physics runs under it);
- ``/effort_controller/commands`` (``std_msgs/Float64MultiArray``, one torque per
  ``--command-joints`` joint in that order), the last command held until the
  next one, from the step after its arrival, clipped to the joints' effort
  limit as hardware would;
- ``--best-effort`` publishes the states best-effort;
- its loop runs under SCHED_FIFO 50 as ros2_control_node's does (where allowed).

Faults to inject: ``--freeze-after S`` (the positions stop changing, the
stamps go on), ``--stop-after S`` (no more states), ``--reset-after S`` (its
sim clock and the arm go back to the start: a reset simulation), ``--rate``
other than 1/dt. It records every state it published and every command it
received in ``--out`` (npz) when it ends.

The test helpers start the project's nodes as processes and poll files and
process states, never wall-clock windows.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config'
ARM_EFFORT_LIMIT = 1e4       # N m: the URDF's joint effort limit (what hardware clips to)


def _parser():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--out', required=True)
    p.add_argument('--rate', type=float, default=1000.0, help='Hz')
    p.add_argument('--duration', type=float, default=8.0,
                   help='s (wall) to run after the first command')
    p.add_argument('--max-wait', type=float, default=120.0,
                   help='s (wall) to wait for a first command, at most')
    p.add_argument('--names', default='gripper_joint,joint2,joint1')
    p.add_argument('--command-joints', default='joint1,joint2')
    p.add_argument('--best-effort', action='store_true')
    p.add_argument('--sim-start', type=float, default=None,
                   help='publish /clock from this time (s) and stamp with it')
    p.add_argument('--q-offset', type=float, nargs=2, default=(0.0, 0.0),
                   help='rad added to q0: the arm does not start on the reference')
    p.add_argument('--freeze-after', type=float, default=None)
    p.add_argument('--stop-after', type=float, default=None)
    p.add_argument('--reset-after', type=float, default=None)
    p.add_argument('--realtime-priority', type=int, default=50,
                   help='SCHED_FIFO priority, as ros2_control_node runs its loop (0: normal)')
    return p


def run_arm(argv=None) -> int:
    """Run the foreign arm (module docstring); return the exit code."""
    opts = _parser().parse_args(argv)
    from rfnn_control.ros.runtime import precise_timers, set_realtime_priority
    set_realtime_priority(opts.realtime_priority, 'foreign_arm')    # before rclpy.init
    precise_timers()
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from rfnn_control.core import params as P
    from rfnn_control.core.system import make_plant
    from rfnn_control.ros.executor import NodeLoop

    cfg = P.load_config()['plant_node']
    cfg['q0'] = [cfg['q0'][0] + opts.q_offset[0], cfg['q0'][1] + opts.q_offset[1]]
    names = opts.names.split(',')
    cmd_joints = opts.command_joints.split(',')
    where = [names.index(j) for j in ('joint1', 'joint2')]
    period, dt = 1.0 / opts.rate, cfg['dt']
    make_plant(cfg).step((0.0, 0.0))     # compile (numba) now, not at the first command
    rclpy.init(args=[])
    node = rclpy.create_node('foreign_arm')
    rel = ReliabilityPolicy.BEST_EFFORT if opts.best_effort else ReliabilityPolicy.RELIABLE
    pub = node.create_publisher(JointState, '/joint_states',
                                QoSProfile(depth=10, reliability=rel))
    pub_clock = node.create_publisher(Clock, '/clock', 10) if opts.sim_start is not None else None
    st = {'plant': make_plant(cfg), 'held': (0.0, 0.0), 'first_cmd': None, 'steps': 0,
          'rows': [], 'cmds': [], 'stop': False}

    def on_command(msg):
        d = list(msg.data)
        st['cmds'].append((time.monotonic(), *d))
        if len(d) != len(cmd_joints):
            return
        by = dict(zip(cmd_joints, d))
        st['held'] = tuple(max(-ARM_EFFORT_LIMIT, min(ARM_EFFORT_LIMIT, by[j]))
                           for j in ('joint1', 'joint2'))
        if st['first_cmd'] is None:
            st['first_cmd'] = time.monotonic()

    sub = node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                   on_command, 10)
    loop = node.loop = NodeLoop(node)     # RealtimeExecutor drives a node's ``loop``
    loop.add_subscription(sub)
    st['t0'] = time.monotonic()

    def stamp_now():
        if opts.sim_start is None:
            return node.get_clock().now().nanoseconds
        return int(round((opts.sim_start + st['steps'] * dt) * 1e9))

    def publish(now, since):
        q1, q2, v1, v2 = st['plant'].joint_state()
        if opts.freeze_after is not None and since >= opts.freeze_after:
            st.setdefault('frozen', (q1, q2, 0.0, 0.0))
            q1, q2, v1, v2 = st['frozen']
        ns = stamp_now()
        msg = JointState(name=names)
        pos, vel, eff = [0.0] * len(names), [0.0] * len(names), [0.0] * len(names)
        applied = st['plant'].applied
        for n, i in enumerate(where):
            pos[i], vel[i], eff[i] = (q1, q2)[n], (v1, v2)[n], applied[n]
        msg.position, msg.velocity, msg.effort = pos, vel, eff
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        if pub_clock is not None:
            c = Clock()
            c.clock.sec, c.clock.nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
            pub_clock.publish(c)
        pub.publish(msg)
        tq1, tq2, tv1, tv2 = st['plant'].joint_state()
        st['rows'].append((ns, now, tq1, tq2, tv1, tv2, *st['held']))

    def on_wake():
        now = time.monotonic()
        if now < loop.deadline:         # woken by a command or housekeeping: not yet due
            return
        # the arm moves in real time whatever this loop does: every dt that passed;
        # before the first command its brakes hold it (it would fall under gravity)
        due = int((now - st['t0']) / dt)
        if st['first_cmd'] is None:
            st['steps'] = due
        for _ in range(min(due - st['steps'], 200)):
            st['plant'].step(st['held'])
            st['steps'] += 1
        st['steps'] = max(st['steps'], due - 200)
        loop.deadline = now + period - ((now - st['t0']) % period)
        if st['first_cmd'] is None:
            # before the controller answers: states at the rate, the arm at rest
            if now - st['t0'] > opts.max_wait:
                loop.stop(3)
            return publish(now, 0.0)
        since = now - st['first_cmd']
        if opts.reset_after is not None and since >= opts.reset_after:
            opts.reset_after = None       # the simulation is reset: clock and arm back
            st['plant'], st['steps'], st['t0'] = make_plant(cfg), 0, now
            st.pop('frozen', None)
        if opts.stop_after is None or since < opts.stop_after:
            publish(now, since)
        if since >= opts.duration:
            loop.stop(0)

    loop.on_wake = on_wake
    loop.deadline = time.monotonic()
    signal.signal(signal.SIGTERM, lambda *a: loop.stop(0))
    code = 0
    try:
        code = loop.spin()
    except KeyboardInterrupt:
        pass
    rows = np.asarray(st['rows'], dtype=float).reshape(-1, 8)
    t0 = st['t0']
    cmds = st['cmds']
    width = max((len(c) for c in cmds), default=1)
    cmd_arr = np.full((len(cmds), width), np.nan)
    for i, c in enumerate(cmds):
        cmd_arr[i, :len(c)] = c
    np.savez(opts.out, rows=rows, cmds=cmd_arr,
             first_cmd=np.nan if st['first_cmd'] is None else st['first_cmd'] - t0)
    node.destroy_node()
    rclpy.try_shutdown()
    return code


# -- helpers for the tests ---------------------------------------------------------
def node_process(node: str, params_files=(), params=None, extra=(), ros_extra=(), log=None,
                 env=None):
    """
    Start one of the project's nodes as ``ros2 run`` would (python -m ...).

    Parameters
    ----------
    node : str
        controller_node, trajectory_node or plant_node.
    params_files : sequence of path
        After config/paper.yaml.
    params : dict, optional
        ``-p node:name:=value`` overrides (lists written as YAML flow sequences).
    extra, ros_extra : sequence of str
        The node's own options, and more ROS arguments.
    log : path, optional
        Where stdout and stderr go.
    env : dict, optional
        The environment (default: this one).

    Returns
    -------
    subprocess.Popen

    """
    cmd = [sys.executable, '-m', f'rfnn_control.ros.{node}', *extra, '--ros-args',
           '--params-file', str(CONFIG / 'paper.yaml')]
    for f in params_files:
        cmd += ['--params-file', str(f)]
    for k, v in (params or {}).items():
        cmd += ['-p', f'{node}:{k}:={_ros_value(v)}']
    cmd += list(ros_extra)
    out = open(log, 'w', encoding='utf-8') if log else subprocess.DEVNULL
    return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env or os.environ,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def recorder_process(out, ready, priority: int = 0, log=None, env=None):
    """Start the project's recorder into ``out``; it writes ``ready`` once subscribed."""
    cmd = [sys.executable, '-m', 'rfnn_control.ros.recorder_node', '-o', str(out),
           '--ready-file', str(ready), '--realtime-priority', str(priority)]
    fh = open(log, 'w', encoding='utf-8') if log else subprocess.DEVNULL
    return subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env or os.environ,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def arm_process(out, log=None, env=None, **options):
    """Start the foreign arm (``run_arm``) with ``--option value`` for each keyword."""
    cmd = [sys.executable, str(Path(__file__).resolve()), '--out', str(out)]
    for k, v in options.items():
        flag = '--' + k.replace('_', '-')
        if v is True:
            cmd.append(flag)
        elif isinstance(v, (list, tuple)):
            cmd += [flag, *map(str, v)]
        elif v is not None:
            cmd += [flag, str(v)]
    fh = open(log, 'w', encoding='utf-8') if log else subprocess.DEVNULL
    return subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env or os.environ,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def _ros_value(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_ros_value(x) for x in v) + ']'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def wait_until(cond, timeout: float, what: str, procs=()):
    """Poll ``cond()`` until true; fail naming ``what`` (or a process that died)."""
    end = time.monotonic() + timeout
    while not cond():
        for name, p in procs:
            if p.poll() is not None:
                raise AssertionError(f'{name} exited with {p.returncode} while waiting for '
                                     f'{what}')
        if time.monotonic() > end:
            raise TimeoutError(f'timed out waiting for {what}')
        time.sleep(0.05)


def stop(proc, timeout: float = 20.0) -> int:
    """SIGINT a process (as Ctrl-C does) and return its exit code (SIGKILL if it hangs)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
    return proc.returncode


if __name__ == '__main__':
    sys.exit(run_arm())
