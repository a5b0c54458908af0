"""The planner's verbs of the ``bite-transfer`` command (sample, plan, evaluate, constraints),
registered in setup.py under the ``bite_transfer.verbs`` entry-point group; common.py holds
what they share."""
