"""
The plant's two ways of stepping: lockstep and free-running (docs/nodes.md).

Lockstep: state k is published, the plant waits for state k's answer and
integrates [t_k, t_{k+1}] under it, as ``core.simulation.simulate`` does.
Free-running: steps on the wall clock; the freshest command applies from the
first substep that starts after it arrived (``core.command_path``).

A stepper reaches the node only through its ``port``: ``publish_state()``
publishes the core plant's current state and returns the wall ns of the
publication, ``wake_at(t)`` sets the loop's deadline, ``finished_run()`` ends
the run, ``stop(code)`` stops the node on an error, ``logger()`` and
``throttle(level, key, text)`` log. Its ``clock`` (``monotonic()`` s and
``time_ns()`` wall ns: the ``time`` module, or a test's fake) is the only
time a stepper reads.
"""
from __future__ import annotations

from dataclasses import dataclass
import time

from ...core.command_path import step_arguments, substep_commands
from ...core.drive import StopReaction

REPUBLISH_AFTER = 0.2   # s (wall) of waiting before a new subscriber gets state k again
REPUBLISH_REPEAT = 5    # ... again every 2 * REPUBLISH_AFTER: this many in all, at most


@dataclass(frozen=True)
class Timing:
    """The parameters changeable while running (plant_node's LIVE), and the period."""

    rtf: float
    command_timeout: float
    watchdog_timeout: float
    hold_timeout: float
    max_catch_up: float
    safe_command: tuple
    period: float

    @classmethod
    def from_params(cls, cfg: dict) -> Timing:
        """
        Return the timing of validated plant parameters.

        Parameters
        ----------
        cfg : dict
            plant_node's validated parameters.

        Returns
        -------
        Timing
            ``period`` = dt / real_time_factor (0 = as fast as possible).

        """
        rtf = cfg['real_time_factor']
        return cls(rtf, cfg['command_timeout'], cfg['watchdog_timeout'], cfg['hold_timeout'],
                   cfg['max_catch_up'], tuple(cfg['safe_command']),
                   cfg['dt'] / rtf if rtf > 0 else 0.0)


class Stepper:
    """
    What both ways of stepping share: the run's clock, start, finish, pause.

    Parameters
    ----------
    plant : ArmPlant or ConstrainedPlant
        The core plant (``step``, ``k``, ``substeps``).
    dt : float
        The step, s.
    n_end : int or None
        Last step of the run (None: until stopped).
    timing : Timing
        The live parameters.
    stats : LoopStats
        Counters and histograms.
    port : object
        The node's side (module docstring).
    clock : object
        ``monotonic()`` and ``time_ns()``: the ``time`` module, or a fake.

    """

    lockstep = False

    def __init__(self, plant, dt: float, n_end, timing: Timing, stats, port, clock=time):
        self.plant, self.dt, self.n_end, self.clock = plant, dt, n_end, clock
        self.timing, self.stats, self.port = timing, stats, port
        self.k = -1                  # last published state
        self.started = False
        self.finished = False
        self.paused = False          # deactivated: no stepping until resume()
        self.t_start = None          # monotonic time of step 0 (re-anchored when paced)
        self.t_wall0 = None          # monotonic time of step 0, for the wall-time figures
        self.step_wall_ns = None     # wall ns the current state went out
        self.last_pub_mono = None
        self.last_cmd_mono = None
        self.deadline = None
        self.safe_steps_taken = 0    # steps pause() integrated under the safe command

    @property
    def watchdog_tripped(self) -> bool:
        """Whether the safe command is in force for lack of commands."""
        return False

    def retime(self, timing: Timing):
        """Take new live parameters; a paced run re-anchors its deadlines at step k."""
        self.timing = timing
        if self.started and timing.rtf > 0:
            self.t_start = self.clock.monotonic() - self.k * timing.period

    def due(self, k: int) -> float:
        """Return the monotonic time step k is due at (paced runs)."""
        return self.t_start + k * self.timing.period

    def set_deadline(self, when):
        """Ask the loop for a wake-up at ``when`` (None: none)."""
        self.deadline = when
        self.port.wake_at(when)

    def start(self):
        """Publish state 0; from here the plant runs."""
        self.started = True
        self.t_start = self.t_wall0 = self.last_cmd_mono = self.clock.monotonic()
        self.publish()

    def publish(self):
        """Publish the core plant's current state (state k)."""
        self.k = self.plant.k
        now_ns = self.port.publish_state()
        jitter = self.timing.period if self.timing.rtf > 0 and not self.lockstep else 0.0
        self.stats.published(self.k, now_ns, jitter)
        # step k's interval starts, for the command path, when state k went out
        # (a plant behind the wall clock measures command ages in real time)
        self.step_wall_ns = now_ns
        self.last_pub_mono = self.clock.monotonic()

    def integrate(self, tau, tau_prev=None, switch=0) -> bool:
        """Step the core plant once; False (and the node stops) if it cannot."""
        try:
            if tau_prev is None:
                self.plant.step(tau)
            else:
                self.plant.step(tau, tau_prev, switch)
            return True
        except (FloatingPointError, ValueError) as exc:
            self.port.logger().error(f'plant stopped at step k={self.k}: {exc}')
            self.finished = True
            self.port.stop(1)
            return False

    def at_end(self) -> bool:
        """Return whether the run's last step is reached (then finish it)."""
        if self.n_end is not None and self.k >= self.n_end:
            self.finished = True
            self.set_deadline(None)
            self.port.finished_run()
            return True
        return False

    def pause(self) -> bool:
        """
        Apply the safe command over one step, publish that state, stop stepping.

        Returns
        -------
        bool
            True if the safe step was taken (False: not started or finished).

        """
        self.paused = True
        self.set_deadline(None)
        if not self.started or self.finished or (self.n_end is not None and self.k >= self.n_end):
            return False
        self._drop_commands()
        if not self.integrate(self.timing.safe_command):
            return False
        self.safe_steps_taken += 1
        self.publish()
        return True

    def resume(self):
        """Step again after ``pause`` (the node calls it on re-activation)."""
        self.paused = False

    def _drop_commands(self):
        """Forget commands not yet integrated (a deactivated drive ignores them)."""


class LockstepStepper(Stepper):
    """
    One state, one answer: deterministic, bit-equal to ``simulate``.

    Pairing rule (docs/nodes.md): a command carries no stamp, so once the
    controller's stamped ``/rfnn_controller/signals`` have been seen a
    command answers state k only together with signals stamped k (the
    controller publishes them right after the command; whichever of the two
    arrives second completes the pair). The pair is the command with the
    signals' publication sequence number (the controller's two writers count
    together; an intruder's count differs), else the newest. A command whose
    signals carry another stamp, one left over when a pair completes, or one
    that arrives while the state is already answered, is ignored and counted
    as unexpected. Before any signals
    (a foreign controller that sends none) the j-th command answers state j.

    """

    lockstep = True

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.cmd_for_k = None          # the command answering state k, not yet integrated
        self.pending_publish = False   # paced: state computed, not yet due
        self.paired = False            # signals seen: pair commands with their stamps
        self._cmds = []                # [(tau, arrival ns, sequence number)] not yet paired
        self._signal = None            # (k, sequence number): signals before their command
        self._subs_k = None            # state the subscriber count was sampled for
        self._min_subs = (0, 0)
        self._repeat_until = None

    # -- commands ---------------------------------------------------------------------
    def on_command(self, tau, arrival_ns: int, seq=None):
        """Take a valid command that arrived at ``arrival_ns`` (wall), sequence ``seq``."""
        if self.cmd_for_k is not None or self.pending_publish:
            return self._extra()
        if not self.paired:
            # the j-th command answers state j (the steps of pause() had none)
            if self.stats.commands + self.safe_steps_taken != self.k:
                return self._extra()
            return self._accept(tau, arrival_ns)
        if self._signal is not None and self._signal[0] == self.k:
            if _same(seq, self._signal[1]):
                for _ in self._cmds:
                    self._extra()          # left over: not this state's answer
                return self._accept(tau, arrival_ns)
            return self._extra()
        self._cmds.append((tau, arrival_ns, seq))

    def on_signals(self, k: int, seq=None):
        """Take the controller's signals stamped k, sequence ``seq`` (they pair a command)."""
        self.paired = True
        if self.cmd_for_k is not None or self.pending_publish:
            return
        if k != self.k:
            if k < self.k:                 # a command of this count answered an earlier state
                late = [c for c in self._cmds if _same(c[2], seq)][-1:]
                self._cmds = [c for c in self._cmds if c not in late]
                for _ in late:
                    self._extra()
            return
        match = [c for c in self._cmds if _same(c[2], seq)]
        if not match:
            self._signal = (k, seq)
            return
        tau, arrival_ns, _ = match[-1]
        for _ in range(len(self._cmds) - 1):
            self._extra()                  # left over: not this state's answer
        self._accept(tau, arrival_ns)

    def _extra(self):
        self.stats.unexpected += 1
        self.port.throttle('warning', 'extra',
                           f"unexpected extra command while waiting for state k={self.k}'s; "
                           'ignored (is a second controller running?)')

    def _accept(self, tau, arrival_ns):
        self._cmds, self._signal = [], None
        self.stats.commands += 1
        self.stats.answered(self.k, arrival_ns)
        self.last_cmd_mono = self.clock.monotonic()
        self.cmd_for_k = tau
        if not self.paused:
            self.advance()

    def _drop_commands(self):
        self._cmds, self._signal = [], None
        if self.pending_publish:           # a computed state goes out before the safe step
            self.pending_publish = False
            self.publish()
        self.cmd_for_k = None

    # -- stepping -----------------------------------------------------------------------
    def advance(self):
        """Integrate state k's answer and publish state k+1 (when due)."""
        if self.at_end() or not self.integrate(self.cmd_for_k):
            return
        self.cmd_for_k = None
        t = self.timing
        if t.rtf > 0:
            now, due = self.clock.monotonic(), self.due(self.k + 1)
            if now < due:
                self.pending_publish = True
                self.set_deadline(due)
                return
            if now - due > t.period:
                self.stats.overruns += 1
        self.publish()

    def on_wake(self, now: float):
        """Publish a computed state once it is due."""
        if self.pending_publish and self.deadline is not None and now >= self.deadline:
            self.pending_publish = False
            self.set_deadline(None)
            self.publish()

    def resume(self):
        """Re-activated: the state's answer, if it came meanwhile, else state k again."""
        super().resume()
        self.last_pub_mono = self.clock.monotonic()
        if self.timing.rtf > 0:
            self.t_start = self.clock.monotonic() - self.k * self.timing.period
        if self.cmd_for_k is not None:
            self.advance()
        else:
            self.publish()

    def check(self, now: float, subscriber_counts):
        """
        Every 20 ms: republish to a joining node, give up after command_timeout.

        Parameters
        ----------
        now : float
            Monotonic seconds.
        subscriber_counts : callable
            Returns (matched /joint_states, matched /clock) subscriptions.

        """
        if self.cmd_for_k is not None or self.pending_publish or self.paused:
            return
        self._maybe_republish(now - self.last_pub_mono, subscriber_counts)
        waited = now - self.last_pub_mono
        if waited > self.timing.command_timeout:
            self.port.timed_out(waited)

    def _maybe_republish(self, waited, subscriber_counts):
        """
        Publish state k again when a node joins while the plant waits for its answer.

        A node restarted while the plant waits never saw state k (/joint_states
        and /clock are volatile): a restarted controller lacks the state to
        answer, a restarted trajectory node the clock. When a subscriber joins
        while the plant has waited over REPUBLISH_AFTER, state k (and its
        /clock) goes out again, same stamp, a few times; a controller that
        already has it ignores the duplicate.
        """
        n = subscriber_counts()
        if self._subs_k != self.k:
            self._subs_k, self._min_subs, self._repeat_until = self.k, n, None
            return
        joined = [i for i, (now_, low) in enumerate(zip(n, self._min_subs)) if now_ > low]
        self._min_subs = tuple(min(a, b) for a, b in zip(n, self._min_subs))
        now = self.clock.monotonic()
        if joined and waited > REPUBLISH_AFTER:
            self.port.republishing(joined, waited)
            self._min_subs = n
            # the new reader may not have matched this writer yet (discovery is
            # per side): say it again a few times while the command is missing
            self._repeat_until = now + REPUBLISH_REPEAT * REPUBLISH_AFTER * 2
        elif not (self._repeat_until is not None and now < self._repeat_until
                  and waited > REPUBLISH_AFTER * 2):
            return
        self.stats.republished += 1
        if self.timing.rtf > 0:
            # paced: resume at the wall clock from here instead of racing
            # through the steps the pause made late
            self.t_start = self.clock.monotonic() - self.k * self.timing.period
        self.publish()


def _same(a, b) -> bool:
    """Whether two publication sequence numbers may pair (unknown pairs with anything)."""
    return a is None or b is None or a == b


class FreeRunningStepper(Stepper):
    """
    Steps on the wall clock under the freshest command (``substep_commands``).

    State 0 is held until its command arrives (``priming``), then the clock
    runs; a command holds at most ``hold_timeout``; the watchdog applies the
    safe command after ``watchdog_timeout`` without commands.

    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.priming = False           # waiting for the first command
        self.tau = self.timing.safe_command   # the command in force
        self.arrivals = []             # (arrival wall ns, tau) since the last step
        self.prev_arrival_ns = None
        self._watchdog = False
        self._steps_without_command = 0
        self._held = None
        # watchdog_action (core/drive.py); the constrained plant has no params: torque
        self.reaction = StopReaction.from_params(getattr(self.plant, 'params', {}))

    @property
    def watchdog_tripped(self) -> bool:
        """Whether the safe command is in force for lack of commands."""
        return self._watchdog

    def start(self):
        """Publish state 0 and hold it until its command arrives."""
        self.priming = True
        super().start()

    def resend(self):
        """
        Publish the held state again (priming: no command has answered it yet).

        /joint_states is volatile: a controller started after the plant never
        saw state 0, so a plant started first re-sends it every
        REPUBLISH_AFTER until a command comes (any start order works by hand).
        """
        self.stats.republished += 1
        self.step_wall_ns = self.port.publish_state()
        self.last_pub_mono = self.clock.monotonic()

    def on_command(self, tau, arrival_ns: int):
        """Take a valid command that arrived at ``arrival_ns`` (wall)."""
        self.stats.commands += 1
        self.last_cmd_mono = self.clock.monotonic()
        if self.paused:
            self._held = tau               # the answer to the state pause() published
            return
        if self.priming:
            return self._run_from(tau)
        if self._watchdog:
            self._watchdog = False
            self.port.logger().info(f'watchdog: commands resumed at k={self.k}'
                                    + self._outage_end())
        self.arrivals.append((arrival_ns, tau))

    def _run_from(self, tau):
        """Start the wall clock at the held state under the first command."""
        self.priming = False
        now = self.clock.monotonic()
        self.t_start = self.last_cmd_mono = now          # t_k on the wall clock: now
        if self.k <= 0:
            self.t_wall0 = now
        else:
            self.t_start = now - self.k * self.timing.period
        self.step_wall_ns = self.prev_arrival_ns = self.clock.time_ns()
        self.tau = tau                     # in force from substep 0 of the held step
        self.set_deadline(self.due(self.k + 1) if self.timing.rtf > 0 else now)

    def on_wake(self, now: float):
        """Step when the next step is due."""
        if self.priming or self.deadline is None:
            return
        if self.timing.rtf > 0 and now < self.deadline:
            return
        self.step(now)

    def step(self, now: float):
        """Integrate [t_k, t_{k+1}] under the commands that arrived meanwhile."""
        if self.at_end():
            return
        t = self.timing
        subs = self.plant.substeps
        prev = self.tau
        # a step with no new command applies the previous one; two in a row
        # means the command in force answers a state more than one step old
        self._steps_without_command = 0 if self.arrivals else self._steps_without_command + 1
        if self._steps_without_command >= 2:
            self.stats.stale += 1
        if self._watchdog:     # the stop reaction until a command comes (on_command clears)
            self.stats.watchdog_steps += 1
            ok = self.integrate(self.reaction.command(self.plant))
        elif t.rtf == 0:
            if self.arrivals:
                self.tau = self.arrivals[-1][1]
            ok = self.integrate(self.tau)
        else:
            # per substep: the freshest command that arrived before it began,
            # or the safe command once that one is older than hold_timeout
            cmds, n_safe, self.tau, self.prev_arrival_ns = substep_commands(
                self.step_wall_ns, t.period / subs * 1e9, subs, self.arrivals, prev,
                self.prev_arrival_ns, t.hold_timeout * 1e9, t.safe_command)
            if n_safe:
                self.stats.safe_steps += 1
            ok = self.integrate(*step_arguments(cmds))
        self.arrivals = []
        if not ok:
            return
        if self._watchdog:
            self.tau = t.safe_command
            self._outage_moved()
        if t.rtf > 0 and now - self.due(self.k + 1) > t.period:
            self.stats.overruns += 1
        self.publish()
        if t.rtf > 0:
            # behind the wall clock (the plant was stalled): catch up, but at
            # most max_catch_up x real time; racing through the backlog would
            # hand the controller hundreds of states in a burst and open the loop
            self.set_deadline(max(self.due(self.k + 1),
                                  self.clock.monotonic() + t.period / t.max_catch_up))
        else:
            self.set_deadline(self.clock.monotonic())

    def check(self, now: float, subscriber_counts=None):
        """Every 20 ms: the held state re-sent while priming, the watchdog."""
        if self.priming and not self.paused and now - self.last_pub_mono > REPUBLISH_AFTER:
            self.resend()
            return
        if self.priming or self.paused or self.last_cmd_mono is None:
            return
        silent = now - self.last_cmd_mono
        if silent > self.timing.watchdog_timeout and not self._watchdog:
            self._watchdog = True
            self.tau = self.timing.safe_command
            self.reaction.safe_command = self.timing.safe_command     # live
            self.reaction.engage(self.plant)
            self._outage = [self.k, self.last_cmd_mono, 0.0]   # tripped at, silent since, moved
            self.port.logger().warning(
                f'watchdog: no command for {silent * 1e3:.0f} ms (> watchdog_timeout '
                f'{self.timing.watchdog_timeout * 1e3:.0f} ms) at k={self.k}; applying '
                f'{self.reaction.describe()}')

    def _outage_moved(self):
        """Track how far the arm moved from where the watchdog tripped (rad)."""
        q, q0 = self.plant.joint_state(), self.reaction.q_hold
        self._outage[2] = max(self._outage[2], abs(q[0] - q0[0]), abs(q[1] - q0[1]))

    def _outage_end(self) -> str:
        """Count the outage that ends now; return what the log says of it."""
        k0, since, moved = self._outage
        text = (f'; {self.clock.monotonic() - since:.3f} s without commands (tripped at k={k0}), '
                f'the arm moved at most {moved * 1e3:.2f} mrad from there')
        self.stats.watchdog_trips += 1
        self.stats.last_outage = text[2:]
        return text

    def _drop_commands(self):
        self.arrivals, self._held = [], None
        self.tau = self.timing.safe_command

    def resume(self):
        """Re-activated: run from the answer that came meanwhile, else prime as at step 0."""
        super().resume()
        self.priming = True
        self._watchdog = False
        self.last_cmd_mono = self.clock.monotonic()
        held, self._held = self._held, None
        if held is None:
            self.publish()                 # state k again: held until its command arrives
        else:
            self._run_from(held)
