"""
Recordings: rosbag2/MCAP reading (``reader``), writing (``writer``), fast CDR (``cdr``).

No ROS: the recorder node uses ``writer``, the analysis uses ``reader``, and
both work without an rclpy install. May import ``interfaces`` and ``core``
(to write a bag from an in-process run).
"""
