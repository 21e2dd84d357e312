"""Calibration of the lateral models: the trajectory stretches and the maximum-likelihood fit."""
