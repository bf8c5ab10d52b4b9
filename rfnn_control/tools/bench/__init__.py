"""
``rfnn bench``: every benchmark, each printing figures (never timed assertions).

Its modules and what they may import: docs/architecture.md (``tools/bench/``).
"""
