"""In-process experiments without ROS: ``rfnn reproduce``, the transport emulation, the outage."""
