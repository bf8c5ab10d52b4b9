"""
Recordings: rosbag2/MCAP reading and writing, fast CDR decoding.

``reader`` opens a bag (streamed; salvaging cut-off files), ``grid`` puts its
messages on the step grid, ``writer`` writes the recorder's MCAP, ``cdr``
decodes the 1 kHz types, ``export`` makes a Foxglove/RViz copy.

No ROS: the recorder node uses ``writer``, the analysis uses ``reader``, and
both work without an rclpy install. May import ``interfaces`` and ``core``
(to write a bag from an in-process run).
"""
