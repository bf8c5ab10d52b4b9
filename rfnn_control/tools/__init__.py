"""Tools on top of every layer: the ``rfnn`` command and the jobs it runs, by job."""
