"""Model weights and Gaussian-mixture moments of a filter bank (paper eqs 1-5).

Weights are kept as log-weights and normalised with logsumexp, so a weight far below the
smallest float is still represented and can recover; the linear-space product of eq. (1)
underflows to an exact zero instead ("lock-out").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from behavior_id.core.filters.batching import broadcast_flat


@njit(cache=True)
def log_weights_kernel(log_w, log_lik, floor, out):
    """Bayes update of ``n`` banks' log-weights (eqs 1-3), then the optional floor.

    ``out_j = log w_j + log p(z | j) - logsumexp_j(log w_j + log p(z | j))``; with ``floor > 0``
    the weights become ``floor + (1 - M floor) w``. A bank whose log-likelihoods contain NaN
    (no measurement) or are all ``-inf`` (no usable information) keeps its prior weights.

    Args:
        log_w, log_lik: (n, M) prior log-weights and log-likelihoods.
        floor: Weight floor in ``[0, 1/M)``.
        out: Output (n, M); may alias ``log_w``.
    """
    n, m = log_w.shape
    log_floor = math.log(floor) if floor > 0.0 else -math.inf
    shrink = math.log1p(-m * floor)
    for t in range(n):
        top = -math.inf
        missing = False
        for j in range(m):
            term = log_w[t, j] + log_lik[t, j]
            missing |= math.isnan(term)  # numba's max() does not propagate NaN: test it
            top = max(top, term)
        if missing or top == -math.inf:
            for j in range(m):
                out[t, j] = log_w[t, j]
            continue
        total = 0.0
        for j in range(m):
            total += math.exp(log_w[t, j] + log_lik[t, j] - top)
        lse = top + math.log(total)  # logsumexp
        # When |top| is huge (an innovation of kilometres), top + log(total) rounds the log term
        # away and the weights no longer sum to one; subtract in two steps then. Elsewhere the
        # one-step form is kept, bit for bit.
        check = 0.0
        for j in range(m):
            check += math.exp(log_w[t, j] + log_lik[t, j] - lse)
        stable = abs(check - 1.0) > 1e-12
        log_total = math.log(total)
        for j in range(m):
            if stable:
                post = (log_w[t, j] + log_lik[t, j] - top) - log_total
            else:
                post = log_w[t, j] + log_lik[t, j] - lse
            if floor > 0.0:  # log(floor + (1 - M floor) w) = logaddexp(log floor, shrink + log w)
                b = shrink + post
                hi = max(log_floor, b)
                post = hi + math.log1p(math.exp(-abs(log_floor - b)))
            out[t, j] = post


@njit(cache=True)
def combine_kernel(w, x, P, x_out, P_out):
    """Mixture moments of ``n`` banks of ``M`` filters (eqs 4-5).

    Args:
        w: (n, M) weights.
        x, P: (n M, 4), (n M, 4, 4); bank t owns rows ``t M .. t M + M - 1``.
        x_out, P_out: Outputs (n, 4), (n, 4, 4).
    """
    n, m = w.shape
    d = np.empty(4)
    for t in range(n):
        base = t * m
        for a in range(4):  # x = sum_j w_j x_j
            acc = 0.0
            for j in range(m):
                acc += w[t, j] * x[base + j, a]
            x_out[t, a] = acc
        for a in range(4):
            for b in range(4):
                P_out[t, a, b] = 0.0
        for j in range(m):  # P = sum_j w_j [(x_j - x)(x_j - x)' + P_j]
            wj = w[t, j]
            for a in range(4):
                d[a] = x[base + j, a] - x_out[t, a]
            for a in range(4):
                for b in range(a, 4):
                    P_out[t, a, b] += wj * (d[a] * d[b] + 0.5 * (P[base + j, a, b]
                                                                 + P[base + j, b, a]))
        for a in range(4):
            for b in range(a + 1, 4):
                P_out[t, b, a] = P_out[t, a, b]


def update_log_weights(log_w: np.ndarray, log_lik: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """Bayes update of model log-weights over the last axis (eqs 1-3), broadcast over the rest.

    ``log w_k^(j) = log w_{k-1}^(j) + log p(z_k | j) - logsumexp_j(...)``. With ``floor > 0`` the
    normalised weights are mixed with the uniform distribution, ``w <- floor + (1 - M floor) w``,
    so every weight stays at least ``floor`` and the sum stays 1 (``floor = 0``: classic MMAE).
    A row whose log-likelihoods contain NaN (no measurement) keeps its prior weights.

    Args:
        log_w: Prior log-weights ``(..., M)``, normalised.
        log_lik: Measurement log-likelihoods ``(..., M)``.
        floor: Weight floor, ``0 <= floor < 1 / M``.

    Returns:
        Posterior log-weights ``(..., M)``.
    """
    log_w = np.asarray(log_w, dtype=np.float64)
    m = log_w.shape[-1]
    if not 0.0 <= floor < 1.0 / m:
        raise ValueError(f"floor must be in [0, 1/M) = [0, {1.0 / m:.4g}); got {floor!r}")
    batch, f = broadcast_flat({"log_w": (log_w, (m,)),
                               "log_lik": (np.asarray(log_lik, dtype=np.float64), (m,))})
    out = np.empty_like(f["log_w"])
    log_weights_kernel(f["log_w"], f["log_lik"], float(floor), out)
    return out.reshape((*batch, m))


def combine(w: np.ndarray, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Moments of a Gaussian mixture, over the model axis (eqs 4-5).

    ``x = sum_j w_j x_j`` and ``P = sum_j w_j [(x_j - x)(x_j - x)' + P_j]``.

    Args:
        w: Weights ``(..., M)`` summing to one.
        x: Component means ``(..., M, 4)``.
        P: Component covariances ``(..., M, 4, 4)``.

    Returns:
        The mixture mean ``(..., 4)`` and covariance ``(..., 4, 4)``.
    """
    w = np.asarray(w, dtype=np.float64)
    m = w.shape[-1]
    batch, f = broadcast_flat({"w": (w, (m,)), "x": (np.asarray(x, float), (m, 4)),
                               "P": (np.asarray(P, float), (m, 4, 4))})
    n = f["w"].shape[0]
    x_out, P_out = np.empty((n, 4)), np.empty((n, 4, 4))
    combine_kernel(f["w"], f["x"].reshape(n * m, 4), f["P"].reshape(n * m, 4, 4), x_out, P_out)
    return x_out.reshape((*batch, 4)), P_out.reshape((*batch, 4, 4))
