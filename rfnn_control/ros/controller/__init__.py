"""
The controller node's logic, without rclpy: what controller_node.py wires to topics and timers.

``session.ControllerSession`` answers the decoded states (docs/nodes.md,
"controller_node"); ``references.ReferenceBuffer`` holds the reference points by
step. They reach ROS only through the port the node passes in, so each is
unit-tested without a ROS graph (test/test_controller_logic.py). Never imports rclpy.
"""
