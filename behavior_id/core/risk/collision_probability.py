"""Probability that two vehicles' rectangles overlap, from their relative-position Gaussian.

With the relative position ``d = p_other - p_ego ~ N(mu, S)`` (``S`` the sum of both
covariances), the vehicles overlap when ``d`` lies in the combined rectangle
``|d_x| <= a``, ``|d_y| <= b`` (``a`` the half-sum of the lengths, ``b`` of the widths). That
probability is a bivariate normal rectangle integral,

    P = int_{-a}^{a} N(x; mu_x, S_xx) [Phi((b - m(x)) / s) - Phi((-b - m(x)) / s)] dx,

    m(x) = mu_y + S_xy / S_xx (x - mu_x),    s^2 = S_yy - S_xy^2 / S_xx,

the inner integral in closed form through the conditional normal of ``d_y`` given ``d_x``. The
outer one is Gauss-Legendre quadrature over ``[-a, a]`` clipped to ``mu_x +- 9 sqrt(S_xx)``,
where the density lives, so that a narrow density is resolved however wide the rectangle is,
and cut where ``m(x) = +-b``, where the inner probability steps.
When ``S_xy = 0`` (the lane-target models never couple the longitudinal and lateral blocks)
the integral factors into two 1-D normal probabilities, computed directly. The kernels are
numba-compiled loops. This replaces the paper's Drezner (1978) series; it agrees with
:func:`scipy.stats.multivariate_normal.cdf` and with Monte Carlo sampling in the tests.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from behavior_id.core.argument_checks import show

#: Gauss-Legendre nodes of the outer integral.
NODES = 32
#: The outer integral is clipped to this many standard deviations around the mean.
SPAN = 9.0
_X, _W = np.polynomial.legendre.leggauss(NODES)


def rectangle_probability(mean: np.ndarray, cov: np.ndarray, half_size: np.ndarray
                          ) -> np.ndarray:
    """``P(|d_x| <= a, |d_y| <= b)`` for ``d ~ N(mean, cov)``, broadcast over leading axes.

    Args:
        mean: Relative position means ``(..., 2)`` [m], ``(x, y)``.
        cov: Their covariances ``(..., 2, 2)`` [m^2], positive definite.
        half_size: Half-sizes ``(a, b)`` ``(..., 2)`` [m] of the combined rectangle, > 0.

    Returns:
        Probabilities ``(...)`` in [0, 1].

    Raises:
        ValueError: On a wrong shape, a non-finite value, a non-positive variance or size.
    """
    mean, cov = np.asarray(mean, np.float64), np.asarray(cov, np.float64)
    half_size = np.asarray(half_size, np.float64)
    if mean.shape[-1:] != (2,) or cov.shape[-2:] != (2, 2) or half_size.shape[-1:] != (2,):
        raise ValueError(f"mean must be (..., 2), cov (..., 2, 2) and half_size (..., 2); got "
                         f"{mean.shape}, {cov.shape}, {half_size.shape}")
    for name, value in (("mean", mean), ("cov", cov), ("half_size", half_size)):
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name} must be finite; got {show(value)}")
    if np.any(half_size <= 0):
        raise ValueError(f"half_size must be > 0; got {show(half_size)}")
    sxx, sxy, syy = cov[..., 0, 0], cov[..., 0, 1], cov[..., 1, 1]
    cond = syy - sxy * sxy / np.where(sxx > 0, sxx, 1.0)
    if np.any(sxx <= 0) or np.any(cond <= 0):
        raise ValueError(f"cov must be positive definite; got {show(cov)}")
    batch = np.broadcast_shapes(mean.shape[:-1], cov.shape[:-2], half_size.shape[:-1])
    mean = np.ascontiguousarray(np.broadcast_to(mean, (*batch, 2)).reshape(-1, 2))
    cov = np.ascontiguousarray(np.broadcast_to(cov, (*batch, 2, 2)).reshape(-1, 2, 2))
    half_size = np.ascontiguousarray(np.broadcast_to(half_size, (*batch, 2)).reshape(-1, 2))
    p = np.empty(len(mean))
    rectangle_kernel(mean, cov, half_size, p)
    return p.reshape(batch)


@njit(cache=True)
def _phi(x: float) -> float:
    """Standard normal CDF."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


@njit(cache=True)
def rectangle_scalar(mx: float, my: float, sxx: float, sxy: float, syy: float, a: float,
                     b: float) -> float:
    """``P(|d_x| <= a, |d_y| <= b)`` for one Gaussian (module docstring), clipped to [0, 1]."""
    sx = math.sqrt(sxx)
    if abs(sxy) <= 1e-12 * math.sqrt(sxx * syy):  # P(|d_x| <= a) P(|d_y| <= b)
        sy = math.sqrt(syy)
        p = ((_phi((a - mx) / sx) - _phi((-a - mx) / sx))
             * (_phi((b - my) / sy) - _phi((-b - my) / sy)))
        return min(max(p, 0.0), 1.0)
    k = sxy / sxx  # slope of E[d_y | d_x = x]
    s = math.sqrt(syy - sxy * k)
    lo = max(-a, mx - SPAN * sx)
    hi = max(lo, min(a, mx + SPAN * sx))
    # cut where E[d_y | x] crosses +-b: the inner probability steps there
    e1 = min(max(mx + (-b - my) / k, lo), hi)
    e2 = min(max(mx + (b - my) / k, lo), hi)
    cuts = (lo, min(e1, e2), max(e1, e2), hi)
    total = 0.0
    for piece in range(3):
        c = 0.5 * (cuts[piece + 1] + cuts[piece])
        h = 0.5 * (cuts[piece + 1] - cuts[piece])
        if h <= 0.0:
            continue
        acc = 0.0
        for j in range(NODES):
            x = c + h * _X[j]
            density = math.exp(-0.5 * ((x - mx) / sx) ** 2) / (math.sqrt(2 * math.pi) * sx)
            m = my + k * (x - mx)
            acc += _W[j] * density * (_phi((b - m) / s) - _phi((-b - m) / s))
        total += h * acc
    return min(max(total, 0.0), 1.0)


@njit(cache=True)
def rectangle_kernel(mean: np.ndarray, cov: np.ndarray, half_size: np.ndarray,
                     out: np.ndarray) -> None:
    """:func:`rectangle_scalar` over ``N`` rows: ``(N, 2)``, ``(N, 2, 2)``, ``(N, 2)``."""
    for i in range(mean.shape[0]):
        out[i] = rectangle_scalar(mean[i, 0], mean[i, 1], cov[i, 0, 0], cov[i, 0, 1],
                                  cov[i, 1, 1], half_size[i, 0], half_size[i, 1])


@njit(cache=True)
def mixture_kernel(ego_pos: np.ndarray, ego_cov: np.ndarray, pos: np.ndarray,
                   cov: np.ndarray, weights: np.ndarray, a: float, b: float,
                   out: np.ndarray) -> None:
    """``out[c, i, t] = sum_j w_ij P(rectangle; pos_ijt - ego_ct, cov_ijt + ego_cov_ct)``.

    Shapes: ``ego_pos (C, H, 2)``, ``ego_cov (C, H, 2, 2)``, ``pos (n, M, H, 2)``,
    ``cov (n, M, H, 2, 2)``, ``weights (n, M)``, ``out (C, n, H)``.
    """
    for c in range(ego_pos.shape[0]):
        for i in range(pos.shape[0]):
            for t in range(pos.shape[2]):
                acc = 0.0
                for j in range(pos.shape[1]):
                    acc += weights[i, j] * rectangle_scalar(
                        pos[i, j, t, 0] - ego_pos[c, t, 0], pos[i, j, t, 1] - ego_pos[c, t, 1],
                        cov[i, j, t, 0, 0] + ego_cov[c, t, 0, 0],
                        cov[i, j, t, 0, 1] + ego_cov[c, t, 0, 1],
                        cov[i, j, t, 1, 1] + ego_cov[c, t, 1, 1], a, b)
                out[c, i, t] = acc
