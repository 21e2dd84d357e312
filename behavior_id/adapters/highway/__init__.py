"""highway-env and gymnasium: lanes, observed traffic, the planner environment, its ids."""
