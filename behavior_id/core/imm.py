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
:class:`~behavior_id.core.mmae_bank.MMAEBank` whose state is mixed before every step. With
``Pi = I`` it is exactly classic MMAE. Because of the mixing, the filters of a track depend on
each other at every cycle; in classic MMAE they run independently.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from behavior_id.core import argument_checks as check
from behavior_id.core.mmae_bank import BankState, MMAEBank
from behavior_id.core.motion_model import MotionModel


def transition_matrix(n_models: int, stay: float) -> np.ndarray:
    """``Pi`` with ``stay`` on the diagonal and the rest shared evenly: ``(M, M)``."""
    if not 0.0 < stay <= 1.0 or n_models < 1:
        raise ValueError(f"stay must be in (0, 1] and n_models >= 1; got {stay!r}, {n_models!r}")
    off = (1.0 - stay) / max(n_models - 1, 1)
    return np.full((n_models, n_models), off) + (stay - off) * np.eye(n_models)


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
    c = mu @ transition  # c_j = sum_i Pi_ij mu_i
    reached = c > 0.0
    omega = mu[:, :, None] * transition[None] / np.where(reached, c, 1.0)[:, None, :]
    # a mode no probability reaches keeps its own filter (mu_j|j = 1)
    omega = np.where(reached[:, None, :], omega, np.eye(len(transition))[None])  # mu_i|j
    x0 = np.einsum("nij,nik->njk", omega, x)  # x0_j = sum_i mu_i|j x_i
    d = x[:, :, None, :] - x0[:, None, :, :]  # x_i - x0_j: (n, i, j, 4)
    # P0_j = sum_i mu_i|j (P_i + d d')
    P0 = np.einsum("nij,nikl->njkl", omega, P) + np.einsum("nij,nijk,nijl->njkl", omega, d, d)
    return x0, 0.5 * (P0 + np.swapaxes(P0, -1, -2)), c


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
                self.state = BankState(x=np.ascontiguousarray(x0), P=np.ascontiguousarray(P0),
                                       log_w=np.log(c))
        super().step(z)
