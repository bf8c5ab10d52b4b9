"""
A client of managed nodes: the standard lifecycle services from outside the node.

``LifecycleClient`` calls ``<node>/get_state`` and ``<node>/change_state``
(lifecycle_msgs) from a node of its own, as ``ros2 lifecycle`` does;
``LifecycleDriver`` owns a context of its own as well (a domain id, the
discovery range), which is what ``rfnn sim`` uses to take the plant and the
controller through their transitions.
"""
from __future__ import annotations

import os
import time

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

TRANSITIONS = {'configure': Transition.TRANSITION_CONFIGURE,
               'cleanup': Transition.TRANSITION_CLEANUP,
               'activate': Transition.TRANSITION_ACTIVATE,
               'deactivate': Transition.TRANSITION_DEACTIVATE,
               'shutdown': Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}
# the primary state each transition leaves from: rclpy's lifecycle node raises
# out of its change_state service (the node dies) for a transition not
# registered from its current state, so the client checks first, as
# `ros2 lifecycle set` does
VALID_FROM = {'configure': 'unconfigured', 'cleanup': 'inactive', 'activate': 'inactive',
              'deactivate': 'active'}
# shutdown has one transition id per primary state it leaves from
SHUTDOWN_FROM = {'unconfigured': Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                 'inactive': Transition.TRANSITION_INACTIVE_SHUTDOWN,
                 'active': Transition.TRANSITION_ACTIVE_SHUTDOWN}


# the state each transition ends in when it succeeds
DESTINATION = {'configure': 'inactive', 'cleanup': 'unconfigured', 'activate': 'active',
               'deactivate': 'inactive', 'shutdown': 'finalized'}
# s to wait for change_state's reply before asking get_state: a server can drop the reply to
# a client whose reply reader it has not discovered yet (ros2/ros2#1253, "failed to send
# response ... (timeout)"), though it made the transition
ANSWER_WAIT = 3.0


class LifecycleError(RuntimeError):
    """A lifecycle service did not answer, or a transition failed; the message says which."""


class NoAnswer(LifecycleError):
    """The service is there but its reply did not come in time."""


class LifecycleClient:
    """
    Get and change the lifecycle state of other nodes.

    Parameters
    ----------
    node : rclpy.node.Node
        The client's own node; spun while waiting for an answer by the
        executor it is in already, else by a private one (a node belongs to
        one executor at a time).
    answer_wait : float
        Seconds to wait for a change_state reply before asking the node's
        state instead (``ANSWER_WAIT``).

    """

    def __init__(self, node, answer_wait: float = ANSWER_WAIT):
        self.node = node
        self.answer_wait = answer_wait
        self.lost_replies = 0          # change_state replies not received (state asked instead)
        self._clients = {}
        self._own_executor = node.executor is None
        # held here: a node refers to its executor weakly
        self._executor = node.executor or SingleThreadedExecutor(context=node.context)
        if self._own_executor:
            self._executor.add_node(node)

    def _client(self, target: str, srv_type, name: str):
        key = (target, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, f'/{target}/{name}')
        return self._clients[key]

    def _call(self, client, request, timeout: float, what: str, answer_wait=None):
        """Wait up to ``timeout`` for the service, then up to ``answer_wait`` for its reply."""
        end = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > end:
                raise LifecycleError(f'{what}: the service {client.srv_name} did not appear '
                                     f'within {timeout:g} s')
            self._executor.spin_once(timeout_sec=0.05)
        wait = max(end - time.monotonic(), 0.0) if answer_wait is None else answer_wait
        reply_by = min(end, time.monotonic() + wait)
        future = client.call_async(request)
        while not future.done():
            if time.monotonic() > reply_by:
                client.remove_pending_request(future)
                raise NoAnswer(f'{what}: no answer from {client.srv_name} within '
                               f'{wait:g} s')
            self._executor.spin_once(timeout_sec=0.05)
        return future.result()

    def wait_for(self, target: str, timeout: float) -> None:
        """
        Wait until ``target``'s lifecycle services are available.

        Parameters
        ----------
        target : str
            The node's name.
        timeout : float
            Wall seconds.

        """
        for srv_type, name in ((GetState, 'get_state'), (ChangeState, 'change_state')):
            client = self._client(target, srv_type, name)
            end = time.monotonic() + timeout
            while not client.service_is_ready():
                if time.monotonic() > end:
                    raise LifecycleError(f'{target}: no lifecycle service {client.srv_name} '
                                         f'within {timeout:g} s (not a managed node, or not '
                                         'started?)')
                self._executor.spin_once(timeout_sec=0.05)

    def get_state(self, target: str, timeout: float = 10.0) -> str:
        """
        Return the label of ``target``'s current state ('unconfigured', 'active', ...).

        Parameters
        ----------
        target : str
            The node's name.
        timeout : float
            Wall seconds for the service to appear and answer.

        Returns
        -------
        str

        """
        end = time.monotonic() + timeout
        client = self._client(target, GetState, 'get_state')
        while True:       # asking again is harmless: a reply lost to discovery is not fatal
            try:
                res = self._call(client, GetState.Request(), max(end - time.monotonic(), 0.0),
                                 f'{target} get_state', self.answer_wait)
                return res.current_state.label
            except NoAnswer:
                if time.monotonic() + 1e-3 >= end:
                    raise NoAnswer(f'{target} get_state: no answer from {client.srv_name} '
                                   f'within {timeout:g} s') from None

    def change_state(self, target: str, transition: str, timeout: float = 30.0) -> bool:
        """
        Ask ``target`` for a transition; return whether it succeeded.

        Parameters
        ----------
        target : str
            The node's name.
        transition : str
            One of TRANSITIONS ('shutdown' from whichever state the node is in).
        timeout : float
            Wall seconds for the service to appear and answer.

        Returns
        -------
        bool
            False if the node refused (its log says why) or the transition
            does not start from the node's current state (nothing is sent); a
            reply lost past ``answer_wait``: docs/nodes.md, "Lifecycle".

        """
        if transition not in TRANSITIONS:
            raise ValueError(f'unknown transition {transition!r}; one of {list(TRANSITIONS)}')
        tid = TRANSITIONS[transition]
        current = self.get_state(target, timeout)
        if transition == 'shutdown':
            if current not in SHUTDOWN_FROM:
                return False
            tid = SHUTDOWN_FROM[current]
        elif VALID_FROM[transition] != current:
            return False
        req = ChangeState.Request()
        req.transition.id = tid
        end = time.monotonic() + timeout
        try:
            res = self._call(self._client(target, ChangeState, 'change_state'), req,
                             max(end - time.monotonic(), 0.0), f'{target} {transition}',
                             self.answer_wait)
            return bool(res.success)
        except NoAnswer:
            # the reply may be lost while the transition was made (or is still running:
            # get_state is answered once it ends); never send the request twice
            self.lost_replies += 1
            return self.get_state(target, max(end - time.monotonic(), self.answer_wait)) \
                == DESTINATION[transition]

    def destroy(self) -> None:
        """Destroy the clients (not the node)."""
        for client in self._clients.values():
            self.node.destroy_client(client)
        self._clients.clear()
        if self._own_executor:
            self._executor.shutdown(timeout_sec=0)


class LifecycleDriver(LifecycleClient):
    """
    A LifecycleClient with a context and a node of its own, for a tool's process.

    Parameters
    ----------
    domain_id : int
        The ROS_DOMAIN_ID of the nodes to drive.
    env : dict, optional
        ROS_* variables in force while the context starts (the discovery
        range, as the nodes were given it).
    name : str
        The client node's name.

    """

    def __init__(self, domain_id: int, env=None, name: str = 'rfnn_sim_lifecycle'):
        self.context = rclpy.Context()
        saved = {k: os.environ.get(k) for k in (env or {}) if k.startswith('ROS_')}
        try:
            for k in saved:
                os.environ[k] = env[k]
            # the tool keeps its own Ctrl-C handling (KeyboardInterrupt)
            rclpy.init(context=self.context, domain_id=domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        super().__init__(rclpy.create_node(name, context=self.context))

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.destroy()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
