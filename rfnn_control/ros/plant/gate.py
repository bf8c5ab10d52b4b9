"""The plant's start gate: step 0 waits until the graph is complete."""
from __future__ import annotations

MATCH_GRACE = 3.0       # s (wall) the start waits for every discovered reader to match


class StartGate:
    """
    When step 0 may be published.

    The gate opens once every topic of the wait spec has its subscriptions
    (besides the plant's own), a lockstep plant sees a command publisher,
    every subscription the graph already shows on the plant's topics has
    matched (or ``MATCH_GRACE`` passed), and all of that held for ``settle``
    wall seconds.

    Parameters
    ----------
    wait_spec : dict
        Topic -> subscriptions it needs besides the plant's own.
    settle : float
        Wall seconds the complete graph must hold before step 0.
    lockstep : bool
        Also wait for a publisher of commands.
    graph : object
        ``seen(topic)`` -> subscriptions other than the plant's,
        ``command_publishers()`` -> int, ``unmatched()`` -> topics whose
        graph subscriptions have not all matched the plant's publisher.
    warn : callable
        ``warn(text)`` logs a warning.

    """

    def __init__(self, wait_spec: dict, settle: float, lockstep: bool, graph, warn):
        self.wait_spec, self.settle, self.lockstep = wait_spec, settle, lockstep
        self.graph, self.warn = graph, warn
        self.reset()

    def reset(self):
        """Close the gate (a new activation waits for the graph again)."""
        self._spec_since = None       # when the wait spec was first met
        self._since = None            # when the whole graph was first ready
        self._warned_unmatched = False

    def graph_ready(self, now: float) -> bool:
        """
        Return whether the graph is complete now.

        Parameters
        ----------
        now : float
            Monotonic seconds.

        Returns
        -------
        bool
            True when step 0 may follow (after ``settle``).

        """
        for topic, n in self.wait_spec.items():
            if self.graph.seen(topic) < n:
                self._spec_since = None
                return False
        if self.lockstep and self.graph.command_publishers() < 1:
            self._spec_since = None
            return False
        if self._spec_since is None:
            self._spec_since = now
        unmatched = self.graph.unmatched()
        if unmatched and now - self._spec_since < MATCH_GRACE:
            # a subscription the graph already shows that matches after state
            # 0 (e.g. a use_sim_time /clock reader) looks like a restarted node
            # and makes a lockstep plant republish state 0; one that can never
            # match (incompatible QoS) delays the start by MATCH_GRACE only
            return False
        if unmatched and not self._warned_unmatched:
            self._warned_unmatched = True
            self.warn(f"starting with unmatched subscriptions on {', '.join(unmatched)} after "
                      f'{MATCH_GRACE:g} s (incompatible QoS?)')
        return True

    def passes(self, now: float) -> bool:
        """
        Return whether step 0 goes out now (the graph complete for ``settle`` s).

        Parameters
        ----------
        now : float
            Monotonic seconds.

        Returns
        -------
        bool
            True once the graph has been complete for ``settle`` seconds.

        """
        if not self.graph_ready(now):
            self._since = None
            return False
        if self._since is None:
            self._since = now
        return now - self._since >= self.settle
