"""Scores of a run against its truth: detection times, latencies, false alarms, confusion."""
