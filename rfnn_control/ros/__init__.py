"""
The ROS 2 nodes and the rclpy glue they share; the layer's place: docs/architecture.md.

The nodes only translate between messages and parameters and the core.
"""
