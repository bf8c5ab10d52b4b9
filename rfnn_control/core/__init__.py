"""
The numerical core: the arm, its friction and deadzone, references, the RFNN and controllers.

No ROS. The nodes and the in-process simulator call the same step functions, so a
lockstep run through the nodes equals ``simulation.simulate`` to the bit
(docs/architecture.md).
"""
