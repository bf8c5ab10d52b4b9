"""``rfnn study``: thousands of in-process runs on Dask, one row each (docs/studies.md)."""
