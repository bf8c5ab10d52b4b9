"""
The controller family: one protocol, one registry, one factory.

- ``base``: what every controller is (:class:`base.Controller`), the state check,
  the tracking errors y1, ẏ1, y2 of (15), (17) and ``rms``.
- ``registry``: every controller by name, the only place a name is spelled: its
  class per task, whether the nodes run it, its kind in the compiled loop
  (core/fast.py) and the parameters a tuner may search.
- ``backstepping``: PD and the four RFNN variants (the paper's law);
  ``baselines``: CT_LuGre, PID_FF, IDEAL (beyond the paper). The constrained
  task's law is ``core.constrained.ConstrainedController``.
- ``factory``: ``make(params)``, the one way to build a controller.

This ``__init__`` imports nothing, and ``base`` and ``registry`` import neither
numba nor a law, so ``core.params`` reads the names at no cost.
"""
