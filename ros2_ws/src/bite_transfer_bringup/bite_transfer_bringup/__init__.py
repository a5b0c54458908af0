"""Whole-graph tooling of the bite-transfer stack: the ``bite-transfer`` command."""
