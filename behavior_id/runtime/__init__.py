"""Running and writing: atomic file writes, the CSV writer, the cell pool and memory readings.

The machinery every study and benchmark shares; no maneuver math, no simulator.
"""
