"""
What a recording says about the controller's own view: its faults and counters, its clock.

:func:`controller_diagnostics` gives the faults and counters of the controller's
``/diagnostics`` status (``controller_node: control``, docs/nodes.md) with the time on the
recording's axis; :func:`clock_findings` says in sentences what a clock-mode recording's
time base is (``Recording.clock``, rfnn_control.bag.clock_time).
"""
from __future__ import annotations

import numpy as np

from ..bag.reader import JOINT_STATES

COUNTERS = ('commands', 'skipped_states', 'bad_states', 'rejected_stamps', 'time_jumps',
            'last_time_jump', 'effort_saturated', 'rate_limited', 'state_period_ms')


def _is_controller(values: dict) -> bool:
    return 'fault' in values and 'time_base' in values


def wall_times(tm):
    """Return a timing entry's wall-clock times: its publish times, else its log times."""
    return tm.get('wall_ns', tm['log_ns'])


def wall_to_time(rec, wall_ns) -> float | None:
    """
    Return the recording's time (s) of a wall-clock instant (a publish time, ns).

    The time of the last state published before it plus the wall time since
    (so a fault after the states stopped lands after them); None without states.
    """
    tm = rec.timing.get(JOINT_STATES)
    if tm is None or not len(tm['stamp_ns']):
        return None
    wall = wall_times(tm)
    order = np.argsort(wall, kind='stable')
    w, st = wall[order], tm['stamp_ns'][order]
    i = max(int(np.searchsorted(w, wall_ns, side='right')) - 1, 0)
    return float((st[i] + (wall_ns - w[i])) * 1e-9)


def controller_diagnostics(rec) -> dict | None:
    """
    Return the controller's faults and last counters from the recorded ``/diagnostics``.

    Parameters
    ----------
    rec : rfnn_control.bag.reader.Recording
        The bag.

    Returns
    -------
    dict or None
        ``faults``: each distinct fault reported, in order (``kind``,
        ``reason``, ``t_s`` on the recording's time axis when it was first
        reported), ``last``: the last report's counters (COUNTERS),
        ``reports``; None when the bag has no report of the controller.

    """
    faults, last, n = [], None, 0
    seen = set()
    for _, wall, statuses in rec.ros_diagnostics:
        for values in statuses.values():
            if not _is_controller(values):
                continue
            n += 1
            last = values
            text = values.get('fault', '')
            if text and text not in seen:
                seen.add(text)
                kind, _, reason = text.partition(': ')
                faults.append({'kind': kind, 'reason': reason, 't_s': wall_to_time(rec, wall)})
    if last is None:
        return None
    return {'faults': faults, 'last': {k: last[k] for k in COUNTERS if k in last},
            'reports': n}


def clock_findings(clock: dict | None, controller: dict | None) -> list:
    """
    Return sentences on a clock-mode recording's time base and the arm's timing.

    Parameters
    ----------
    clock : dict or None
        ``Recording.clock`` (``timing.clock`` in metrics.json).
    controller : dict or None
        :func:`controller_diagnostics`.

    Returns
    -------
    list of str
        Empty for a recording on the step grid.

    """
    if not clock:
        return []
    how = ("from the controller's t_ref signal" if clock['reference_time_from'] == 't_ref'
           else 'inferred from the first signal of each run (the controller sent no t_ref)')
    out = [f"Time base clock: t is the arm's own stamps from the controller's first answered "
           f"state, the reference time {how}; {len(clock['runs'])} run(s) of the reference "
           f"({clock['restarts']} restart(s)), grid step {clock['step_s'] * 1e3:g} ms."]
    p = clock.get('state_period')
    if p:
        out.append(f"The arm sent a state every {p['median_ms']:.4f} ms (median; mean "
                   f"{p['mean_ms']:.4f} ms, jitter {p['jitter_std_us']:.0f} µs std, "
                   f"{p['jitter_max_us']:.0f} µs at most), {p['stalls']['count']} stall(s) "
                   f"longer than 3 periods (the longest {p['stalls']['longest_ms']:.1f} ms).")
    a, lat = clock.get('answered'), clock.get('turnaround_us')
    if a:
        text = (f"The controller answered {a['answered']} of {a['states']} states "
                f"({100 * a['share']:.1f} %)")
        if lat:
            text += (f"; its signals went out {lat['median']:.0f} µs after the state (median, "
                     f"99th percentile {lat['p99']:.0f} µs)")
        out.append(text + '.')
    if clock.get('commands_limited'):
        out.append(f"{clock['commands_limited']} command(s) were changed by the output limits "
                   '(effort_limits, effort_rate_limits).')
    for f in (controller or {}).get('faults', []):
        at = '' if f['t_s'] is None else f" at t = {f['t_s']:.3f} s"
        out.append(f"Fault {f['kind']}{at}: {f['reason']}")
    return out


__all__ = ['clock_findings', 'controller_diagnostics', 'wall_to_time']
