"""
``rfnn bench``: every benchmark, each printing figures (never timed assertions).

``bench`` (the command and its table of benchmarks), ``bench_floor`` (rclpy's
and Fast DDS's floor), ``bench_suite`` (the suite's realtime and lockstep
runs), ``soak`` (the realtime suite for minutes), ``bench_read`` (reading a
bag) and ``study_bench`` (the study path).

The top of tools: may import every layer and ``tools.sim``, ``tools.study``
and ``tools.experiments``; nothing in tools imports it.
"""
