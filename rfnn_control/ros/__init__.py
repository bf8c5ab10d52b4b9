"""
The ROS 2 nodes: plant, controller, trajectory and recorder, and what they share.

The nodes only translate between messages and parameters and the core; the
physics and the control laws live in ``rfnn_control.core``. May import
``interfaces``, ``core`` and ``bag`` (the recorder's writer). Every rclpy
detail the nodes share (executor, parameters, QoS, serialized messages,
start-up) lives in a module of its own here.
"""
