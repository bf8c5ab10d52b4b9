"""
rfnn_control: Park & Han (2011)'s backstepping + RFNN control of a two-link arm, in ROS 2.

Layers, each importing only the ones below it: ``interfaces`` < ``core`` < ``bag`` <
``analysis``; ``ros`` (the nodes); ``tools`` (the ``rfnn`` command) on top
(docs/architecture.md, enforced by test/test_layering.py).
"""
