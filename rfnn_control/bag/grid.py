"""
A recording's messages as columns, then as arrays on the step grid.

:func:`rfnn_control.bag.reader.read_bag` streams a bag's messages through
:class:`Columns` (typed arrays of their numbers); :func:`assemble` puts the columns on
the grid k the stamps give, by the rules of docs/analysis.md ("How a bag becomes
arrays"): of messages with the same k the last received wins.
"""
from __future__ import annotations

from array import array

import numpy as np

from ..interfaces import (CLOCK, COMMANDS, DIAGNOSTICS, JOINT_NAMES, JOINT_STATES,
                          PARAMETER_EVENTS, plane_xy, ROS_DIAGNOSTICS, SIGNALS, stamp_ns, step_ns,
                          steps_of_ns, TRUE_SIGNALS)
from ..interfaces import POINT as REF_POINT, TRAJECTORY as REF_TRAJECTORY

# a per-step topic silent this long (wall time) has a gap: a node was
# stopped, stalled or restarted; in a healthy run messages come every ms
# (free-running) or as fast as the loop goes (lockstep)
GAP_WALL_S = 0.5
GAP_STEPS = 20     # stamp holes longer than this are reported one by one
GAP_STAMPED = (JOINT_STATES, SIGNALS, TRUE_SIGNALS)
GAP_WALL = (JOINT_STATES, COMMANDS, SIGNALS)
MATCH_WINDOW = 1000   # signals searched ahead for a command's τd


def assign(col, idx, vals) -> None:
    """``col[idx] = vals`` as a loop in order would do it: of repeated indices the last wins."""
    idx = np.asarray(idx, dtype=np.int64)
    if idx.size:
        _, first_from_end = np.unique(idx[::-1], return_index=True)
        keep = idx.size - 1 - first_from_end
        col[idx[keep]] = np.asarray(vals)[keep]


class _Ragged:
    """Float sequences of any length, one per message, in one flat array."""

    def __init__(self):
        self.flat, self.start, self.size = array('d'), array('q'), array('q')

    def add(self, values):
        self.start.append(len(self.flat))
        self.size.append(len(values))
        self.flat.extend(values)

    def freeze(self, order):
        """Return (flat values, starts, sizes) with the messages in ``order``."""
        return (_np(self.flat, float), _np(self.start, np.int64)[order],
                _np(self.size, np.int64)[order])

    @staticmethod
    def element(frozen, rows, i):
        """Element ``i`` of each row (NaN where a row is shorter), and which rows have it."""
        flat, start, size = frozen
        has = size[rows] > i
        out = np.full(len(rows), np.nan)
        out[has] = flat[start[rows][has] + i]
        return out, has


class _StampedStates:
    """A stamped JointState topic: stamps, log and wall times, names, its arrays as columns."""

    def __init__(self, fields=('position',)):
        self.stamp, self.log, self.wall = array('q'), array('q'), array('q')
        self.name_id = array('q')
        self.names = []                # distinct name tuples, in order of appearance
        self._ids = {}
        self._last = (None, -1)        # the last name list seen (kept alive) and its id
        self.fields = {f: _Ragged() for f in fields}

    def add(self, log, msg, wall):
        self.stamp.append(stamp_ns(msg.header.stamp))
        self.log.append(log)
        self.wall.append(wall)
        self.name_id.append(self._name_id(msg.name))
        for f, r in self.fields.items():
            r.add(getattr(msg, f))

    def _name_id(self, name):
        # the fast decoder hands a topic's repeated names as one list object
        if name is self._last[0]:
            return self._last[1]
        key = tuple(str(n) for n in name)
        i = self._ids.setdefault(key, len(self.names))
        if i == len(self.names):
            self.names.append(key)
        self._last = (name, i)
        return i

    def __len__(self):
        return len(self.log)

    def by_step(self, dt_ns):
        """Return the messages sorted by (k, log time), as a dict of arrays."""
        stamp, log = _np(self.stamp, np.int64), _np(self.log, np.int64)
        k = steps_of_ns(stamp, dt_ns)
        order = np.lexsort((log, k))          # stable: equal (k, log) keep their order
        out = {'k': k[order], 'log': log[order], 'stamp': stamp[order],
               'wall': _np(self.wall, np.int64)[order],
               'name_id': _np(self.name_id, np.int64)[order],
               'names': self.names}
        for f, r in self.fields.items():
            out[f] = r.freeze(order)
        return out


class _Trajectory:
    """The reference chunks' points as columns: stamp, offset, receive time, q_d, q̇_d, q̈_d."""

    ARRAYS = (('positions', 'qref'), ('velocities', 'qdref'), ('accelerations', 'qddref'))

    def __init__(self):
        self.stamp, self.offset, self.log = array('q'), array('q'), array('q')
        # per point and joint j (in JOINT_NAMES order), per array: value and presence
        self.value = {(nm, j): array('d') for _, nm in self.ARRAYS for j in (1, 2)}
        self.present = {key: array('b') for key in self.value}
        self.messages = 0

    def add(self, log, msg):
        self.messages += 1
        stamp = stamp_ns(msg.header.stamp)
        jn = list(msg.joint_names)
        order = [jn.index(j) for j in JOINT_NAMES] if all(j in jn for j in JOINT_NAMES) else [0, 1]
        for p in msg.points:
            off = p.time_from_start
            self.stamp.append(stamp)
            self.offset.append(int(off.sec) * 1_000_000_000 + int(off.nanosec))
            self.log.append(log)
            for attr, nm in self.ARRAYS:
                seq = getattr(p, attr)
                for j, o in enumerate(order, start=1):
                    has = o < len(seq)
                    self.value[(nm, j)].append(float(seq[o]) if has else np.nan)
                    self.present[(nm, j)].append(has)

    def __len__(self):
        return self.messages


class Columns:
    """
    What :func:`assemble` needs of a bag, filled one decoded message at a time.

    Per topic only numbers are kept (typed arrays); diagnostics are kept as
    dicts and parameter events as messages (a few per run).
    """

    def __init__(self):
        self.states = {JOINT_STATES: _StampedStates(('position', 'velocity', 'effort')),
                       SIGNALS: _StampedStates(), TRUE_SIGNALS: _StampedStates()}
        self.point = {'stamp': array('q'), 'log': array('q'), 'x': array('d'), 'y': array('d')}
        self.trajectory = _Trajectory()
        self.clock = array('q')
        self.commands = {'log': array('q'), 'wall': array('q'), 'c1': array('d'),
                         'c2': array('d'), 'n': array('q')}
        self.diagnostics = []          # [(log time ns, {status name: {key: value}})]
        self.ros_diagnostics = []      # /diagnostics: [(log, wall ns, {status: {key: value}})]
        self.parameter_events = []     # [(log time ns, message)]: a few per run
        self.decoded = {}              # contract topic -> messages decoded
        self.first_wall = None         # the earliest wall time of a decoded message

    def add(self, key, log, msg, wall=None):
        """
        Take one decoded message of contract topic ``key`` logged at ``log`` (ns).

        ``wall`` is its wall-clock time (the MCAP publish time; default ``log``).
        """
        wall = log if wall is None else wall
        self.decoded[key] = self.decoded.get(key, 0) + 1
        self.first_wall = wall if self.first_wall is None else min(self.first_wall, wall)
        if key in self.states:
            self.states[key].add(log, msg, wall)
        elif key == REF_POINT:
            pt = msg.point
            x, y = plane_xy(pt.x, pt.y, pt.z, msg.header.frame_id)
            for name, v in (('stamp', stamp_ns(msg.header.stamp)), ('log', log), ('x', x),
                            ('y', y)):
                self.point[name].append(v)
        elif key == REF_TRAJECTORY:
            self.trajectory.add(log, msg)
        elif key == CLOCK:
            self.clock.append(stamp_ns(msg.clock))
        elif key == COMMANDS:
            d = msg.data
            self.commands['log'].append(log)
            self.commands['wall'].append(wall)
            self.commands['n'].append(len(d))
            self.commands['c1'].append(float(d[0]) if len(d) >= 1 else np.nan)
            self.commands['c2'].append(float(d[1]) if len(d) >= 2 else np.nan)
        elif key == DIAGNOSTICS:
            self.diagnostics.append((log, _diagnostic(msg)))
        elif key == ROS_DIAGNOSTICS:
            self.ros_diagnostics.append((log, wall, _diagnostic(msg)))
        elif key == PARAMETER_EVENTS:
            self.parameter_events.append((log, msg))

    def has(self, key) -> bool:
        """Whether any message of contract topic ``key`` was decoded."""
        return self.decoded.get(key, 0) > 0


def _diagnostic(msg) -> dict:
    return {str(s.name): {'level': int(s.level), 'message': str(s.message),
                          **{str(kv.key): str(kv.value) for kv in s.values}}
            for s in msg.status}


def _np(a, dtype):
    # a view: the columns are complete when read, and a copy would double the peak
    return np.frombuffer(a, dtype=dtype) if len(a) else np.zeros(0, dtype)


def assemble(cols: Columns, dt: float, notes: list, joints=JOINT_NAMES, by_order=False):
    """
    Put a bag's columns on the step grid.

    Parameters
    ----------
    cols : Columns
        The bag's messages.
    dt : float
        The step (s) the stamps are on.
    notes : list
        What is odd about the bag is appended here.
    joints : sequence of str, optional
        The names of q1, q2 in /joint_states (the recorded ``joints``).
    by_order : bool, optional
        Match the commands to the signals by publish order
        (:func:`match_by_publish_order`: a clock-mode recording, whose output
        limits change commands), not by τd.

    Returns
    -------
    tuple
        (data, k, timing, diagnostics) as :class:`~rfnn_control.bag.reader.Recording` holds them.

    """
    dt_ns = step_ns(dt)
    js, sig, tru = (cols.states[key].by_step(dt_ns) for key in GAP_STAMPED)
    pts = _sorted_points(cols.point, dt_ns)
    traj = _sorted_trajectory(cols.trajectory, dt_ns)
    clock = np.sort(steps_of_ns(_np(cols.clock, np.int64), dt_ns), kind='stable')

    kmin, kmax = _grid(js, sig, tru, clock, pts, traj)
    k = np.arange(kmin, kmax + 1, dtype=np.int64)
    n = len(k)
    data = {'t': k * dt}
    if len(js['k']):
        _put_states(js, data, kmin, n, notes, tuple(joints))
    _put_trajectory(traj, data, kmin, n)
    for name, col in (('xref', 'x'), ('yref', 'y')):
        _put(data, name, pts['k'], pts[col], kmin, n)
    for source in (sig, tru):
        _put_named(source, data, kmin, n)
    cmd = _by_arrival(cols.commands)
    ks_cmd = _put_commands(cmd, js, sig, data, kmin, n, notes, by_order)

    timing = {}
    for key, s in ((JOINT_STATES, js), (SIGNALS, sig), (TRUE_SIGNALS, tru), (REF_POINT, pts)):
        if len(s['k']):
            timing[key] = {'stamp_ns': s['stamp'], 'k': s['k'], 'log_ns': s['log']}
            if 'wall' in s:
                timing[key]['wall_ns'] = s['wall']
    if ks_cmd is not None:
        timing[COMMANDS] = {'log_ns': cmd['log'], 'wall_ns': cmd['wall'], 'k': ks_cmd}
    if len(clock):
        timing[CLOCK] = {'k': clock}
    return data, k, timing, sorted(cols.diagnostics, key=lambda d: d[0])


def _by_arrival(commands):
    """Return the commands' columns in log-time order (a salvaged file is in write order)."""
    order = np.argsort(_np(commands['log'], np.int64), kind='stable')
    return {name: _np(col, np.int64 if name in ('log', 'wall', 'n') else float)[order]
            for name, col in commands.items()}


def _sorted_points(point, dt_ns):
    stamp, log = _np(point['stamp'], np.int64), _np(point['log'], np.int64)
    k = steps_of_ns(stamp, dt_ns)
    order = np.lexsort((log, k))
    return {'k': k[order], 'log': log[order], 'stamp': stamp[order],
            'x': _np(point['x'], float)[order], 'y': _np(point['y'], float)[order]}


def _sorted_trajectory(traj: _Trajectory, dt_ns):
    # a point's time is its message's stamp plus its time_from_start
    k = steps_of_ns(_np(traj.stamp, np.int64) + _np(traj.offset, np.int64), dt_ns)
    order = np.lexsort((_np(traj.log, np.int64), k))
    out = {'k': k[order]}
    for key in traj.value:
        out[key] = (_np(traj.value[key], float)[order],
                    _np(traj.present[key], np.int8)[order].astype(bool))
    return out


def _grid(js, sig, tru, clock, pts, traj):
    """(kmin, kmax): the plant's states; without them, whatever else is stamped."""
    for source in (js, sig, tru):
        if len(source['k']):
            return int(source['k'][0]), int(source['k'][-1])
    for ks in (clock, pts['k'], traj['k']):
        if len(ks):
            return int(ks.min()), int(ks.max())
    return 0, -1


def _put(data, name, ks, vals, kmin, n):
    """Write ``vals`` at steps ``ks`` into column ``name`` (made if a step is on the grid)."""
    i = np.asarray(ks, dtype=np.int64) - kmin
    inside = (i >= 0) & (i < n)
    if inside.any():
        if name not in data:
            data[name] = np.full(n, np.nan)
        assign(data[name], i[inside], np.asarray(vals)[inside])


def _put_states(js, data, kmin, n, notes, joints=JOINT_NAMES):
    jn = list(js['names'][js['name_id'][0]])
    if all(j in jn for j in joints):
        order = [jn.index(j) for j in joints]
    else:
        order = [0, 1]
        notes.append(f'{JOINT_STATES} joint names are {jn}, not {list(joints)}: '
                     'taking them in order')
    for name in ('q_1', 'q_2', 'qd_1', 'qd_2', 'tau_1', 'tau_2'):
        data[name] = np.full(n, np.nan)
    i = js['k'] - kmin
    rows = np.arange(len(i))
    for j, o in enumerate(order, start=1):
        for field, name, shift in (('position', 'q', 0), ('velocity', 'qd', 0),
                                   ('effort', 'tau', 1)):
            # effort at k: torque over [t_{k-1}, t_k]  ->  row k-1 (SimResult convention)
            v, has = _Ragged.element(js[field], rows, o)
            has &= i >= shift
            assign(data[f'{name}_{j}'], i[has] - shift, v[has])


def _put_trajectory(traj, data, kmin, n):
    for j in (1, 2):
        for _, nm in _Trajectory.ARRAYS:
            v, has = traj[(nm, j)]
            _put(data, f'{nm}_{j}', traj['k'][has], v[has], kmin, n)


def _runs(ids):
    """[(start, end)] of the runs of equal values in ``ids``."""
    if not len(ids):
        return []
    cut = np.flatnonzero(ids[1:] != ids[:-1]) + 1
    bounds = np.concatenate(([0], cut, [len(ids)]))
    return list(zip(bounds[:-1], bounds[1:]))


def _put_named(s, data, kmin, n) -> None:
    """
    Put columns from JointStates used as named-value vectors into ``data``.

    Per run of messages with the same names, one array assignment per name;
    of messages with the same k the last received wins; a message with fewer
    values than names gives NaN for the rest.
    """
    for a, b in _runs(s['name_id']):
        names = s['names'][s['name_id'][a]]
        ks = s['k'][a:b]
        last = np.append(ks[1:] != ks[:-1], True)           # the last of each k
        rows = np.arange(a, b)[last]
        idx = ks[last] - kmin
        inside = (idx >= 0) & (idx < n)
        if not inside.any():
            continue
        for c, name in enumerate(names):
            v, _ = _Ragged.element(s['position'], rows, c)
            if name not in data:
                data[name] = np.full(n, np.nan)
            data[name][idx[inside]] = v[inside]


def _named_value(s, name):
    """Each message's value of ``name`` (the last of that name), NaN where it has none."""
    out = np.full(len(s['k']), np.nan)
    for i, names in enumerate(s['names']):
        if name not in names:
            continue
        c = len(names) - 1 - names[::-1].index(name)
        rows = np.flatnonzero(s['name_id'] == i)
        out[rows] = _Ragged.element(s['position'], rows, c)[0]
    return out


def _put_commands(cmd, js, sig, data, kmin, n, notes, by_order=False):
    """Put the commands at the steps they answer; return those steps (-1: none), or None."""
    count = len(cmd['log'])
    if not count:
        return None
    data['cmd_1'], data['cmd_2'] = np.full(n, np.nan), np.full(n, np.nan)
    ks, matched, how = match_commands(cmd, js, sig, kmin, by_order)
    data['_cmd_matching'] = how
    unmatched = int(np.sum(~matched))
    if unmatched:
        notes.append(f'{COMMANDS}: {unmatched} of {count} commands could not be '
                     'assigned to a step')
    if len(js['k']) and count != len(js['k']):
        notes.append(f"{COMMANDS}: {count} commands for {len(js['k'])} states; matched {how}")
    use = matched & (cmd['n'] >= 2)
    for c in (1, 2):
        _put(data, f'cmd_{c}', ks[use], cmd[f'c{c}'][use], kmin, n)
    if 'tau_d_1' in data:
        both = np.isfinite(data['cmd_1']) & np.isfinite(data['tau_d_1'])
        differ = (data['cmd_1'] != data['tau_d_1']) | (data['cmd_2'] != data['tau_d_2'])
        mism = int(np.sum(both & differ))
        data['_cmd_limited'] = mism
        if mism and by_order:
            notes.append(f"{COMMANDS}: {mism} command(s) differ from the law's tau_d at their "
                         'step: the output limits (effort_limits, effort_rate_limits) '
                         'changed them')
        elif mism:
            notes.append(f"{COMMANDS}: {mism} command(s) differ from the controller's own "
                         'tau_d signal at the matched step')
    return np.where(matched, ks, -1)


def match_commands(cmd, js, sig, kmin, by_order=False):
    """
    Return the step k each command answers, whether it answers one, and how that was decided.

    With the controller's signals (stamped, holding the τd it sent) each
    command is matched to the next signal with the same τd, exactly, in any
    mode; ``by_order``, to the signal published next
    (:func:`match_by_publish_order`). Without them, the i-th command answers
    the i-th state (lockstep: exactly one command per state, in order; a
    truncated bag just lacks the last ones); with more commands than states,
    by arrival time.
    """
    count = len(cmd['log'])
    if by_order and len(sig['k']):
        order = np.argsort(sig['wall'], kind='stable')
        return (*match_by_publish_order(cmd, sig['wall'][order], sig['k'][order]),
                'by publish order: each answers the signals published next')
    if len(sig['k']):
        found = _match_by_tau_d(cmd, sig)
        if found is not None and np.sum(found[1]) >= 0.9 * count:
            return (*found, "by the τd of the controller's stamped signals")
    every = np.ones(count, dtype=bool)
    if len(js['k']):
        by_arrival = np.argsort(js['log'], kind='stable')
        lts, ks = js['log'][by_arrival], js['k'][by_arrival]
        if count <= len(ks):
            return ks[:count], every, 'in order, one per /joint_states message'
        idx = np.searchsorted(lts, cmd['log'], side='right') - 1
        return (ks[np.maximum(idx, 0)], idx >= 0,
                'by arrival time (more commands than states)')
    return (np.arange(kmin, kmin + count, dtype=np.int64), every,
            'in order from the first step (no /joint_states)')


def match_by_publish_order(cmd, sig_wall, sig_k):
    """
    Return (steps, matched) of the commands: each answers the signal published next.

    Parameters
    ----------
    cmd : dict
        The commands' columns (``wall`` = publish times, in arrival order).
    sig_wall, sig_k : numpy.ndarray
        The signals' publish times and steps, in publish order.

    Returns
    -------
    tuple of numpy.ndarray
        The step of each command and whether it answers one: the controller
        publishes a command, then the signals of the same state, so a
        command answers the first signal published after it, unless another
        command comes first (a command without signals: the safe command).

    """
    order = np.argsort(cmd['wall'], kind='stable')   # log times may go back (a reset)
    wall = cmd['wall'][order]
    out = np.zeros(len(wall), dtype=np.int64)
    matched = np.zeros(len(wall), dtype=bool)
    if not len(sig_wall):
        return out, matched
    nxt = np.searchsorted(sig_wall, wall, side='left')
    after = np.append(wall[1:], np.iinfo(np.int64).max)
    ok = nxt < len(sig_wall)
    ok[ok] &= sig_wall[nxt[ok]] <= after[ok]
    ks, got = np.zeros_like(out), np.zeros_like(matched)
    ks[ok], got[ok] = sig_k[nxt[ok]], True
    out[order], matched[order] = ks, got
    return out, matched


def _match_by_tau_d(cmd, sig):
    """Return (steps, matched) of the commands by the next signal with their τd; None without."""
    first = sig['names'][sig['name_id'][0]]
    n_first = sig['position'][2][0]
    if not all(x in first[:n_first] for x in ('tau_d_1', 'tau_d_2')):
        return None
    s1 = _named_value(sig, 'tau_d_1').tolist()
    s2 = _named_value(sig, 'tau_d_2').tolist()
    sk = sig['k']
    out = np.zeros(len(cmd['log']), dtype=np.int64)
    matched = np.zeros(len(out), dtype=bool)
    p, m = 0, len(s1)
    for c, (n, d0, d1) in enumerate(zip(cmd['n'].tolist(), cmd['c1'].tolist(),
                                        cmd['c2'].tolist())):
        if n < 2:
            continue
        for i in range(p, min(p + MATCH_WINDOW, m)):
            if s1[i] == d0 and s2[i] == d1:
                out[c], matched[c] = sk[i], True
                p = i + 1
                break
    return out, matched


def find_gaps(cols: Columns, dt: float, names: dict | None = None) -> list:
    """
    Where a recording has holes, as (topic, kind, t1, t2, text).

    - kind "stamps": a stamped per-step topic skips steps (sim time t1 to t2,
      the last stamp before and the first after the hole): a free-running
      plant went on while the controller was away, or the plant was;
    - kind "receive": a per-step topic has no message for more than
      GAP_WALL_S of wall time (the messages' publish times; t1, t2 in s since
      the bag's first message): in lockstep a restarted controller shows only
      this way, the plant waited and no step is missing.

    Parameters
    ----------
    cols : Columns
        The bag's messages.
    dt : float
        The step (s).
    names : dict, optional
        {contract topic: topic in the bag}, for the texts.

    Returns
    -------
    list
        The gaps, stamp holes first.

    """
    names = names or {}
    out = []
    first = cols.first_wall or 0
    for key in GAP_STAMPED:
        st = cols.states[key]
        ks = np.unique(steps_of_ns(_np(st.stamp, np.int64), step_ns(dt))).tolist()
        topic = names.get(key, key)
        short = [0, 0]
        for a, b in zip(ks, ks[1:]):
            if b - a > GAP_STEPS:
                t1, t2 = a * dt, b * dt
                out.append((topic, 'stamps', t1, t2,
                            f'{topic}: gap from t={t1:.3f} s to t={t2:.3f} s '
                            f'({b - a - 1} steps missing)'))
            elif b - a > 1:          # a lagging controller skipping stale states
                short[0] += 1
                short[1] += b - a - 1
        if short[0]:
            out.append((topic, 'short', float('nan'), float('nan'),
                        f'{topic}: {short[0]} short gap(s) of at most {GAP_STEPS - 1} steps, '
                        f'{short[1]} steps missing in all'))
    for key in GAP_WALL:
        wall = cols.commands['wall'] if key == COMMANDS else cols.states[key].wall
        lts = np.sort(_np(wall, np.int64)).tolist()
        topic = names.get(key, key)
        # free-running, state 0 is held until its command arrives: the first
        # interval of /joint_states is the start-up, not a gap
        for i in range(2 if key == JOINT_STATES else 1, len(lts)):
            d = (lts[i] - lts[i - 1]) * 1e-9
            if d > GAP_WALL_S:
                t1, t2 = (lts[i - 1] - first) * 1e-9, (lts[i] - first) * 1e-9
                out.append((topic, 'receive', t1, t2,
                            f'{topic}: gap from {t1:.3f} s to {t2:.3f} s after the first '
                            f'message (wall time; {d:.2f} s without a message, after '
                            f'message {i} of {len(lts)})'))
    return out
