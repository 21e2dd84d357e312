"""Ground truth: synthetic runs, lane changes from positions and from a simulator's truth."""
