"""Test-wide settings: every pytest process gets its own ROS 2 domain and
localhost-only discovery, so node tests never talk to other runs."""
import os

os.environ["ROS_DOMAIN_ID"] = str(110 + os.getpid() % 100)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
