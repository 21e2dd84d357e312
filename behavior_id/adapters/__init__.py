"""Adapters from highway-env and gymnasium to the pure core (the only modules importing them)."""
