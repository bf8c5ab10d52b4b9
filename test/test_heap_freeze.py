"""
The managed nodes freeze their heap after configure (``runtime.freeze_heap``).

``rfnn sim`` configures plant and controller through ``~/change_state``, after
``run_node`` froze the start-up heap; what configure builds (the core, numba's
code) must be frozen too, else one full collection of the configured
controller (20-25 ms) skips ~20 states of a free-running loop. A test's own
process is left alone; here the node process is emulated by the flag.
"""
import gc

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rfnn_control.ros import runtime  # noqa: E402
from rfnn_control.ros.controller_node import ControllerNode  # noqa: E402
from rfnn_control.ros.plant_node import PlantNode  # noqa: E402


@pytest.fixture()
def node_process(ros_domain):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    runtime._HEAP['own_process'] = True
    gc.unfreeze()
    yield ctx
    runtime._HEAP['own_process'] = False
    gc.unfreeze()
    rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('kind', [ControllerNode, PlantNode])
def test_configure_freezes_and_cleanup_thaws_the_heap(node_process, kind):
    node = kind(context=node_process)
    try:
        assert gc.get_freeze_count() == 0
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        # everything configure built is out of the collector's reach
        assert gc.get_freeze_count() > 10000, gc.get_freeze_count()
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert gc.get_freeze_count() == 0
    finally:
        node.destroy_node()


def test_a_test_process_is_left_alone():
    gc.unfreeze()
    runtime.freeze_heap()
    assert gc.get_freeze_count() == 0
