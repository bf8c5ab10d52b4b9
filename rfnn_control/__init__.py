"""
rfnn_control: Park & Han (2011)'s backstepping + RFNN control of a two-link arm, in ROS 2.

The package is built in layers; each imports only from the layers below it
(docs/architecture.md):

- ``interfaces``: the contract (topics, types, QoS, joint and signal names,
  step <-> stamp), pure data;
- ``core``: the numerics (plant, friction, deadzone, references, RFNN,
  estimators, controllers, simulator), no ROS;
- ``bag``: reading and writing rosbag2/MCAP recordings, no ROS;
- ``analysis``: metrics, figures and reports from recordings or runs;
- ``ros``: the nodes, which only translate between ROS and the core;
- ``tools``: the ``rfnn`` command and what it runs (sim, bench, studies,
  reproduction).
"""
