"""``bite-transfer``: the command and its verb discovery (main.py)."""
