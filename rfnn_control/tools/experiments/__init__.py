"""
In-process experiments: the paper's cases and the command path, without ROS.

``reproduce`` (``rfnn reproduce``: the paper's cases, Table 3, figures),
``transport`` (the free-running command path, emulated in-process) and
``outage`` (a loss of commands: how far the arm moves under each stop
reaction).

May import ``interfaces``, ``core``, ``bag`` and ``analysis``; never ROS, and
no other part of tools.
"""
