"""Detection time of a maneuver from a bank's weight history.

Detection time is the time from the maneuver's onset until the true model's weight exceeds a
threshold and stays the largest weight from then until the end of the run or maneuver. "Largest"
allows ties (``w_true >= w_j`` for every j). The time of the first correct argmax, the first
sample at which the true model's weight is strictly the largest, is recorded too.

Default threshold: 0.9, posterior odds of at least 9:1 for the true maneuver against all others
together. A classifier that acts on the label then errs at most one time in ten by its own
account, and the value sits between a bare majority (0.5, which with three models can hold while
the truth is still in doubt) and certainty (0.99, which the weights reach late under noise).
"""

from __future__ import annotations

import numpy as np

DEFAULT_THRESHOLD = 0.9


def _window(times: np.ndarray, weights: np.ndarray, true_model: np.ndarray | int,
            onset: np.ndarray | float, end: np.ndarray | float | None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    times = np.asarray(times, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim < 2 or weights.shape[-2] != times.shape[0]:
        raise ValueError(f"weights must have shape (..., {times.shape[0]}, M) to match times; "
                         f"got {weights.shape}")
    batch = weights.shape[:-2]
    m = weights.shape[-1]
    true_model = np.broadcast_to(np.asarray(true_model), batch)
    if not np.issubdtype(true_model.dtype, np.integer) or np.any((true_model < 0)
                                                                 | (true_model >= m)):
        raise ValueError(f"true_model must be integer indices in [0, {m}); got {true_model!r}")
    onset = np.broadcast_to(np.asarray(onset, dtype=np.float64), batch)[..., None]
    end = np.broadcast_to(np.asarray(np.inf if end is None else end, dtype=np.float64),
                          batch)[..., None]
    w_true = np.take_along_axis(weights, true_model[..., None, None], axis=-1)[..., 0]
    largest = np.all(w_true[..., None] >= weights, axis=-1)
    others = np.where(np.arange(m) == true_model[..., None, None], -np.inf, weights)
    strictly = w_true > others.max(axis=-1)
    inside = (times >= onset) & (times <= end)
    return times, w_true, largest, strictly, inside


def _first_time(times: np.ndarray, hit: np.ndarray, onset: np.ndarray | float) -> np.ndarray:
    idx = np.argmax(hit, axis=-1)
    found = hit.any(axis=-1)
    batch = hit.shape[:-1]
    onset = np.broadcast_to(np.asarray(onset, dtype=np.float64), batch)
    return np.where(found, times[idx] - onset, np.nan)


def detection_time(times: np.ndarray, weights: np.ndarray, true_model: np.ndarray | int,
                   onset: np.ndarray | float = 0.0, end: np.ndarray | float | None = None,
                   threshold: float = DEFAULT_THRESHOLD) -> np.ndarray:
    """Latency from onset to a lasting detection of the true model.

    Args:
        times: Sample times ``(T,)`` [s].
        weights: Weight histories ``(..., T, M)``.
        true_model: Index of the true model, int or ``(...)``.
        onset: Maneuver onset [s], scalar or ``(...)``.
        end: End of the maneuver or run [s]; ``None`` for the last sample.
        threshold: Weight the true model must exceed, in ``(0, 1)``.

    Returns:
        Latency [s] ``(...)`` from onset, NaN where the maneuver is never detected.
    """
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold must be in (0, 1); got {threshold!r}")
    times, w_true, largest, _, inside = _window(times, weights, true_model, onset, end)
    # stays largest from k until the end of the window: reverse cumulative AND over the window
    ok = largest | ~inside
    stays = np.flip(np.logical_and.accumulate(np.flip(ok, axis=-1), axis=-1), axis=-1)
    return _first_time(times, inside & stays & (w_true > threshold), onset)


def first_argmax_time(times: np.ndarray, weights: np.ndarray, true_model: np.ndarray | int,
                      onset: np.ndarray | float = 0.0,
                      end: np.ndarray | float | None = None) -> np.ndarray:
    """Latency from onset to the first sample where the true model's weight is strictly largest.

    Args:
        times: Sample times ``(T,)`` [s].
        weights: Weight histories ``(..., T, M)``.
        true_model: Index of the true model, int or ``(...)``.
        onset: Maneuver onset [s].
        end: End of the maneuver or run [s]; ``None`` for the last sample.

    Returns:
        Latency [s] ``(...)``, NaN where the true model is never the largest.
    """
    times, _, _, strictly, inside = _window(times, weights, true_model, onset, end)
    return _first_time(times, inside & strictly, onset)
