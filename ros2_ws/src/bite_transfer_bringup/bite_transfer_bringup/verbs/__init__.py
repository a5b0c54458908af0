"""The verbs this package contributes: ``run`` and ``nodes`` (argument parsing only; the logic is in api/)."""
