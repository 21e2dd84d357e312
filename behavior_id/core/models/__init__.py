"""Motion models: the state transition of each maneuver hypothesis (``MotionModel`` family)."""
