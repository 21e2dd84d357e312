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
the integral factors into two 1-D normal probabilities, computed directly. This replaces the
paper's Drezner (1978) series: it is exact for ``S_xy = 0`` up to the
quadrature, vectorised, and agrees with :func:`scipy.stats.multivariate_normal.cdf` and with
Monte Carlo sampling in the tests.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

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
    mean = np.broadcast_to(mean, (*batch, 2)).reshape(-1, 2)
    cov = np.broadcast_to(cov, (*batch, 2, 2)).reshape(-1, 2, 2)
    half_size = np.broadcast_to(half_size, (*batch, 2)).reshape(-1, 2)
    p = np.empty(len(mean))
    coupled = np.abs(cov[:, 0, 1]) > 1e-12 * np.sqrt(cov[:, 0, 0] * cov[:, 1, 1])
    free = ~coupled
    if free.any():  # P = P(|d_x| <= a) P(|d_y| <= b)
        m, h = mean[free], half_size[free]
        sd = np.sqrt(np.stack([cov[free, 0, 0], cov[free, 1, 1]], axis=-1))
        p[free] = np.prod(ndtr((h - m) / sd) - ndtr((-h - m) / sd), axis=-1)
    if coupled.any():
        p[coupled] = _quadrature(mean[coupled], cov[coupled], half_size[coupled])
    return np.clip(p, 0.0, 1.0).reshape(batch)


def _quadrature(mean: np.ndarray, cov: np.ndarray, half_size: np.ndarray) -> np.ndarray:
    """The outer integral by Gauss-Legendre quadrature (module docstring), rows ``(N,)``."""
    sxx, sxy, syy = cov[..., 0, 0], cov[..., 0, 1], cov[..., 1, 1]
    cond = syy - sxy * sxy / sxx
    mx, my = mean[..., 0], mean[..., 1]
    a, b = half_size[..., 0], half_size[..., 1]
    sx = np.sqrt(sxx)
    s = np.sqrt(cond)
    k = sxy / sxx  # slope of E[d_y | d_x = x]
    lo = np.maximum(-a, mx - SPAN * sx)
    hi = np.maximum(lo, np.minimum(a, mx + SPAN * sx))
    # break the outer interval where E[d_y | x] crosses the rectangle's edges +-b: there the
    # inner probability steps (sharply when the correlation is high)
    safe_k = np.where(np.abs(k) > 0, k, 1.0)
    edges = np.where(np.abs(k)[..., None] > 0,
                     mx[..., None] + (np.stack([-b, b], axis=-1) - my[..., None])
                     / safe_k[..., None], lo[..., None])
    cuts = np.sort(np.concatenate([lo[..., None], np.clip(edges, lo[..., None],
                                                          hi[..., None]), hi[..., None]],
                                  axis=-1), axis=-1)
    c = 0.5 * (cuts[..., 1:] + cuts[..., :-1])  # (..., 3) pieces: x = c + h t
    h = 0.5 * (cuts[..., 1:] - cuts[..., :-1])
    x = c[..., None] + h[..., None] * _X  # (..., 3, NODES)
    mx_, sx_ = mx[..., None, None], sx[..., None, None]
    density = np.exp(-0.5 * ((x - mx_) / sx_) ** 2) / (np.sqrt(2 * np.pi) * sx_)
    m = my[..., None, None] + k[..., None, None] * (x - mx_)  # E[d_y | d_x = x]
    b_, s_ = b[..., None, None], s[..., None, None]
    inner = ndtr((b_ - m) / s_) - ndtr((-b_ - m) / s_)
    p = np.sum(h * np.sum(_W * density * inner, axis=-1), axis=-1)
    return p
