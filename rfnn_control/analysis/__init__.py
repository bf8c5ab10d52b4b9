"""Analysis: metrics, figures and reports from a recording or an in-process run."""
