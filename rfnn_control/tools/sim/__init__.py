"""
The node suite as OS processes: ``rfnn sim`` and what it runs on.

``suite`` (``Suite``: the nodes' processes, their lifecycle, ``Suite.watch``,
the one loop that watches a running suite and samples its processes from
/proc; ``rfnn sim``), ``split_hosts`` (``rfnn sim --split-hosts``: the suite
over two hosts) and ``netns`` (the two hosts: network namespaces).

May import every layer below tools; imports no other part of tools.
"""
