"""The Interacting Multiple Model filter (IMM), batched: the paper's alternative to classic MMAE.

IMM differs from classic MMAE by one step before each cycle, the interaction (mixing). With mode
probabilities ``mu_i`` and a Markov mode-transition matrix ``Pi`` (``Pi_ij`` = P(mode i -> j)):

    c_j      = sum_i Pi_ij mu_i                                  (predicted mode probability)
    mu_i|j   = Pi_ij mu_i / c_j                                  (mixing probabilities)
    x0_j     = sum_i mu_i|j x_i
    P0_j     = sum_i mu_i|j (P_i + (x_i - x0_j)(x_i - x0_j)')

Each filter j then predicts and updates from ``(x0_j, P0_j)``, and the mode probabilities
become ``mu_j = c_j L_j / sum_k c_k L_k`` with ``L_j`` the innovation likelihood. That is
classic MMAE's weight update (eqs 1-3) with ``c`` as the prior, so :class:`IMMBank` is an
:class:`~behavior_id.core.filters.mmae_bank.MMAEBank` whose state is mixed before every step. With
``Pi = I`` it is classic MMAE, except that the mixing works on weights, not log-weights: a
weight below ``exp(-745)`` becomes 0 and, with ``Pi = I``, stays there (classic MMAE keeps it).
Because of the mixing, the filters of a track depend on each other at every cycle; in classic
MMAE they run independently.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from behavior_id.core import argument_checks as check
from behavior_id.core.filters.mmae_bank import BankState, MMAEBank
from behavior_id.core.models.motion_model import MotionModel


def transition_matrix(n_models: int, stay: float) -> np.ndarray:
    """``Pi`` with ``stay`` on the diagonal and the rest shared evenly: ``(M, M)``."""
    if not 0.0 < stay <= 1.0 or n_models < 1:
        raise ValueError(f"stay must be in (0, 1] and n_models >= 1; got {stay!r}, {n_models!r}")
    off = (1.0 - stay) / max(n_models - 1, 1)
    return np.full((n_models, n_models), off) + (stay - off) * np.eye(n_models)


@njit(cache=True)
def mix_kernel(mu, x, P, transition, x_out, P_out, c_out):
    """:func:`mix` for ``n`` tracks: ``mu (n, M)``, ``x (n, M, 4)``, ``P (n, M, 4, 4)``."""
    n, m = mu.shape
    for t in range(n):
        for j in range(m):
            c = 0.0
            for i in range(m):
                c += transition[i, j] * mu[t, i]  # c_j = sum_i Pi_ij mu_i
            c_out[t, j] = c
            for k in range(4):
                x_out[t, j, k] = 0.0
                for col in range(4):
                    P_out[t, j, k, col] = 0.0
            for i in range(m):
                # mu_i|j = Pi_ij mu_i / c_j; a mode no probability reaches keeps its filter
                w = transition[i, j] * mu[t, i] / c if c > 0.0 else (1.0 if i == j else 0.0)
                for k in range(4):
                    x_out[t, j, k] += w * x[t, i, k]  # x0_j = sum_i mu_i|j x_i
            for i in range(m):
                w = transition[i, j] * mu[t, i] / c if c > 0.0 else (1.0 if i == j else 0.0)
                if w == 0.0:
                    continue
                for k in range(4):
                    dk = x[t, i, k] - x_out[t, j, k]
                    for col in range(k, 4):
                        # P0_j = sum_i mu_i|j (P_i + (x_i - x0_j)(x_i - x0_j)')
                        P_out[t, j, k, col] += w * (P[t, i, k, col]
                                                    + dk * (x[t, i, col] - x_out[t, j, col]))
            for k in range(4):
                for col in range(k):
                    P_out[t, j, k, col] = P_out[t, j, col, k]


def mix(mu: np.ndarray, x: np.ndarray, P: np.ndarray, transition: np.ndarray
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IMM's interaction step (module docstring), batched over tracks.

    Args:
        mu: Mode probabilities ``(n, M)``.
        x: Per-model means ``(n, M, 4)``.
        P: Per-model covariances ``(n, M, 4, 4)``.
        transition: ``Pi`` ``(M, M)``, rows summing to one.

    Returns:
        Mixed means ``(n, M, 4)``, mixed covariances ``(n, M, 4, 4)`` and the predicted mode
        probabilities ``c (n, M)``.
    """
    mu = np.ascontiguousarray(mu, dtype=np.float64)
    x = np.ascontiguousarray(x, dtype=np.float64)
    P = np.ascontiguousarray(P, dtype=np.float64)
    x0, P0, c = np.empty(x.shape), np.empty(P.shape), np.empty(mu.shape)
    mix_kernel(mu, x, P, np.ascontiguousarray(transition, dtype=np.float64), x0, P0, c)
    return x0, P0, c


class IMMBank(MMAEBank):
    """An IMM filter for ``n`` tracks with the models of a maneuver bank.

    Args:
        models, dt, Q, R, x0, P0, n_tracks: As for :class:`MMAEBank`.
        transition: Mode-transition matrix ``Pi`` ``(M, M)``: ``Pi_ij`` = P(mode i -> j) per
            step, rows summing to one.

    Raises:
        ValueError: On a bad argument (as :class:`MMAEBank`), or a transition matrix of the
            wrong shape, with a negative entry or a row not summing to one.
    """

    def __init__(self, models: Sequence[MotionModel], dt: float, Q: np.ndarray, R: np.ndarray,
                 x0: np.ndarray, P0: np.ndarray, *, transition: np.ndarray,
                 n_tracks: int | None = None) -> None:
        super().__init__(models, dt, Q, R, x0, P0, n_tracks=n_tracks)
        m = self.n_models
        pi = check.float_array("transition", transition, [(m, m)])
        if not np.all(np.isfinite(pi)) or np.any(pi < 0) or not np.allclose(pi.sum(axis=1), 1.0,
                                                                             atol=1e-12):
            raise ValueError(f"transition must be a stochastic matrix (entries >= 0, rows "
                             f"summing to 1); got {check.show(pi)}")
        self.transition = pi.copy()

    def step(self, z: np.ndarray) -> None:
        """Mix, then predict and update every filter (a NaN row: mix and predict only)."""
        if self.n_tracks:
            s = self.state
            x0, P0, c = mix(np.exp(s.log_w), s.x, s.P, self.transition)
            with np.errstate(divide="ignore"):  # a mode that cannot be reached: weight 0
                self.state = BankState(x=x0, P=P0, log_w=np.log(c))
        super().step(z)
