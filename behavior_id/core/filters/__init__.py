"""Estimators: the batched Kalman steps, the mixture, the MMAE and IMM banks, predictions."""
