"""
The numerical core: the arm, its friction and deadzone, references, the RFNN and controllers.

Pure Python with numpy and numba; never imports rclpy or any other layer
but ``rfnn_control.interfaces`` (the signal names). The nodes and the
in-process simulator call the same step functions (``ArmPlant.step``,
``BacksteppingController.update``, ``command_path.substep_commands``), so a
lockstep run through the nodes equals ``simulation.simulate`` to the bit.
Parameters come from config/*.yaml through ``params``.
"""
