"""
Analysis: metrics, figures and reports from a recording or an in-process run.

May import ``interfaces``, ``core`` and ``bag``; never ROS. ``report`` reads a
bag into the signals of ``core.simulation.SimResult`` and writes
metrics.json and report.md; ``figures`` and ``paper_figures`` draw them.
"""
