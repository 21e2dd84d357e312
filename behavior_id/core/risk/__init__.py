"""Risk: surrogate metrics, the taxonomy, collision probability, risk maps, pair risk, planner."""
