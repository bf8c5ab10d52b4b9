"""
The plant node's logic, without rclpy: what plant_node.py wires to topics and timers.

``gate.StartGate`` decides when step 0 may be published (graph readiness),
``stepping.LockstepStepper`` and ``stepping.FreeRunningStepper`` step the
core plant under the commands (lockstep: one paired answer per state;
free-running: the command path of ``core.command_path``), ``stats.LoopStats``
keeps the counters, latency and jitter histograms and the diagnostics values.
They reach ROS only through the small ports the node passes in, so each is
unit-tested without a ROS graph (test/test_plant_logic.py). May import
``interfaces`` and ``core``; never rclpy.
"""
