"""Experiment studies: each reads an experiment file and writes tables and figures."""
