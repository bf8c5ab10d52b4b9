"""
Tools on top of every layer: the ``rfnn`` command and the jobs it runs.

``cli`` (the command), ``suite`` (``rfnn sim``: the nodes as processes),
``bench``/``bench_suite``/``soak`` (benchmarks), ``reproduce`` (the paper's
tables and figures) and ``transport`` (the free-running command path,
emulated in-process). May import every other layer; nothing imports tools.
"""
