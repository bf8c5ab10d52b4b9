"""The node suite as OS processes: ``rfnn sim``, split hosts, netns (docs/architecture.md)."""
