"""
Tools on top of every layer: the ``rfnn`` command and the jobs it runs, grouped by job.

At the top level: ``cli`` (the command: it imports a subcommand's module only
to run it), ``animate``, ``paramdoc`` (``rfnn params``) and
``foxglove_layout``. The subpackages:

- ``sim``: the node suite as OS processes (``rfnn sim``), split hosts, netns;
- ``experiments``: in-process experiments (``rfnn reproduce``, the transport
  emulation, the command outage);
- ``study``: ``rfnn study`` (specs, the Dask runs, report.md);
- ``bench``: ``rfnn bench`` and every benchmark, the soak among them.

May import every other layer; nothing imports tools. Inside, only ``bench``
imports the other subpackages (``sim``, ``study``, ``experiments``); those
import no other subpackage, and ``experiments`` and ``study`` never import
ROS (test/test_layering.py).
"""
