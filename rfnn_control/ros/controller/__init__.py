"""
The controller node's logic, without rclpy: what controller_node.py wires to topics and timers.

``session.ControllerSession`` takes decoded states and reference points, picks
the joints by name (``core.joints``), keeps the states waiting for their
reference and answers the newest one through the core controller, the
approach and the output limits (``core.shaping``), under the fault rules of
``core.supervision``, in either time base (stamps: the simulation; clock: an
arm on its own clock). ``references.ReferenceBuffer`` holds the reference
points by step. They reach ROS only through the small port the node passes
in, so each is unit-tested without a ROS graph (test/test_controller_logic.py).
May import ``interfaces`` and ``core``; never rclpy.
"""
