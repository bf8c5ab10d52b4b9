"""
The plant node's logic, without rclpy: what plant_node.py wires to topics and timers.

``gate.StartGate`` (when step 0 may go out), ``stepping`` (the lockstep and
free-running steppers), ``stats.LoopStats`` (counters and histograms), each
unit-tested without a ROS graph through its port (test/test_plant_logic.py).
Never imports rclpy.
"""
