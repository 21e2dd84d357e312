"""Synthetic ground truth from the motion models, and noisy position measurements."""

from __future__ import annotations

import numpy as np

from behavior_id.core.models.motion_model import transition


def simulate(params: np.ndarray, x0: np.ndarray, steps: int, dt: float,
             process_noise: np.ndarray | None = None) -> np.ndarray:
    """Roll a motion model forward: ``x_{k+1} = f(x_k) + w_k``.

    Args:
        params: Packed model parameters ``(..., 9)``.
        x0: Initial states ``(..., 4)``.
        steps: Number of steps K.
        dt: Sampling time T [s].
        process_noise: Additive noise ``w_k`` of shape ``(..., K, 4)``, or ``None`` for none.

    Returns:
        States ``(..., K + 1, 4)``, the first being ``x0``.
    """
    x = np.asarray(x0, dtype=np.float64)
    out = [np.broadcast_to(x, np.broadcast_shapes(x.shape, (*np.shape(params)[:-1], 4)))]
    for k in range(steps):
        x = transition(out[-1], params, dt)
        if process_noise is not None:
            x = x + process_noise[..., k, :]
        out.append(x)
    return np.stack(out, axis=-2)


def measure(states: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Position measurements ``z = H x + v``, with ``H`` picking ``(x, y)``.

    Args:
        states: States ``(..., 4)``.
        noise: Measurement noise ``v`` ``(..., 2)`` [m].

    Returns:
        Measured positions ``(..., 2)``.
    """
    return states[..., [0, 2]] + noise
