"""Detection metrics for lane changes in traffic: latency, lead before crossing, false alarms.

Weights are indexed like the bank's models: 0 straight, 1 left, 2 right (direction +1 is left,
-1 right). Times are step indices times ``dt``.
"""

from __future__ import annotations

import numpy as np

from behavior_id.core.scoring.detection import detection_time

LABELS = ("straight", "left", "right")


def model_of_direction(direction: np.ndarray) -> np.ndarray:
    """Model index of a lane-change direction: +1 (left) -> 1, -1 (right) -> 2."""
    return np.where(np.asarray(direction) > 0, 1, 2)


def event_detections(weights: np.ndarray, onset: int, end: int, first: int, dt: float,
                     threshold: float) -> tuple[np.ndarray, int]:
    """Lasting detection time of every model within one event.

    Args:
        weights: The vehicle's weight history ``(T, M)`` over steps ``first .. first + T - 1``.
        onset, end: The event's onset and end steps.
        first: Step of the first row of ``weights``.
        dt: Sampling time [s].
        threshold: Detection threshold.

    Returns:
        Detection latency [s] from onset for each model ``(M,)`` (NaN if none) and the index of
        the model detected first (``-1`` for none).
    """
    times = (first + np.arange(weights.shape[0])) * dt
    m = weights.shape[1]
    latency = np.array([detection_time(times, weights, j, onset * dt, end * dt, threshold)
                        for j in range(m)])
    return latency, (int(np.nanargmin(latency)) if np.isfinite(latency).any() else -1)


def false_alarms(weights: np.ndarray, straight: np.ndarray, threshold: float) -> int:
    """Count rising edges of a lane-change detection during straight driving.

    Args:
        weights: Weight history ``(T, M)`` of one vehicle.
        straight: Mask ``(T,)`` of the steps that count as straight driving.
        threshold: Detection threshold.

    Returns:
        The number of steps at which some lane-change weight rises above the threshold (and is
        the largest) while the vehicle drives straight.
    """
    alarm = (weights[:, 1:].max(axis=1) > threshold) & (weights.argmax(axis=1) > 0)
    rising = alarm & ~np.concatenate([[False], alarm[:-1]])
    return int(np.sum(rising & straight))


def confusion(true_model: np.ndarray, weights: np.ndarray, m: int = 3) -> np.ndarray:
    """Step-level confusion matrix: rows the true maneuver, columns the weights' argmax.

    Args:
        true_model: True model index per step ``(T,)``.
        weights: Weights ``(T, M)``.
        m: Number of models.

    Returns:
        Counts ``(M, M)``.
    """
    out = np.zeros((m, m), dtype=np.int64)
    np.add.at(out, (true_model, weights.argmax(axis=1)), 1)
    return out
