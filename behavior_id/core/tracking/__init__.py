"""Banks over traffic: tracks by vehicle id, settings, variants, lane rules, noise, recordings.

The layer between the estimators (:mod:`behavior_id.core.filters`) and a source of traffic:
what a bank needs to follow vehicles that appear, change lanes and leave.
"""
