"""Logic behind the verbs, usable without the command line (api/nodes.py: the ament index)."""
