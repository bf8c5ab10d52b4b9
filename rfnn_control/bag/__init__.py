"""
Recordings: rosbag2/MCAP reading (``reader``), writing (``writer``) and fast CDR decoding (``cdr``).

No ROS: the recorder node uses ``writer``, the analysis uses ``reader``, and
both work without an rclpy install. May import ``interfaces`` and ``core``
(to write a bag from an in-process run).
"""
