"""
``rfnn study``: thousands of in-process runs on Dask, one row each.

``study`` (the command, the runs, the journal and the tables), ``study_spec``
(the YAML spec, checked whole and expanded into runs) and ``study_report``
(report.md and its figures).

May import ``interfaces``, ``core``, ``bag`` and ``analysis``; never ROS, and
no other part of tools.
"""
