"""Trained model files shipped with the planner (constraint_mlp.pt: the Learned Constraints
goal-check MLP, see bite_transfer_planner.goals.learned)."""
