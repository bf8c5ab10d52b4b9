"""Recordings: rosbag2/MCAP reading and writing, fast CDR decoding; no ROS."""
