"""Behavior-conditioned trajectory prediction: every model's Gaussian over a horizon.

Each model of a vehicle's bank is propagated forward with its own motion model, the EKF
predict without updates:

    x_{t+1} = f_j(x_t),    P_{t+1} = F_j P_t F_j' + Q_j,

so that at every horizon time the vehicle's future state is the Gaussian mixture
``sum_j w_j N(x_j(t), P_j(t))`` with the bank's current weights ``w_j`` (its moments are eqs
(4)-(5)). The prediction step may differ from the bank's sampling time ``dt``: each prediction
step is then made of :func:`substeps_of` predicts of ``step / k <= dt`` (one Euler step of a
longer step can diverge where the bank's own does not), and the process noise per predict is
scaled by ``step / (k dt)``, which is exact for the white-noise part of a random walk and an
assumption otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import positive_scalar
from behavior_id.core.filters import kalman
from behavior_id.core.filters.mixture import combine
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.constant_velocity import ConstantVelocity

#: Default horizon [s].
HORIZON = 5.0
POSITION = [0, 2]


def propagate(x: np.ndarray, P: np.ndarray, params: np.ndarray, Q: np.ndarray, dt: float,
              steps: int, substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Repeated EKF predicts, broadcast over leading axes.

    Args:
        x: States ``(..., 4)``.
        P: Covariances ``(..., 4, 4)``.
        params: Packed model parameters ``(..., 9)``.
        Q: Process noise per sub-step ``(..., 4, 4)``.
        dt: Output step [s].
        steps: Number of output steps H >= 1.
        substeps: Predicts of ``dt / substeps`` per output step (:func:`substeps_of`).

    Returns:
        Means ``(..., H, 4)`` and covariances ``(..., H, 4, 4)`` at ``dt, 2 dt, ..., H dt``.
    """
    if not isinstance(steps, int | np.integer) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1; got {steps!r}")
    if not isinstance(substeps, int | np.integer) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1; got {substeps!r}")
    batch, f = kalman.flat_predict_inputs(x, P, params, Q)
    dt = positive_scalar("dt", dt)
    n = f["x"].shape[0]
    means, covs = np.empty((int(steps), n, 4)), np.empty((int(steps), n, 4, 4))
    kalman.propagate_kernel(f["x"], f["P"], f["params"], f["Q"], dt / int(substeps),
                            int(substeps), means, covs)
    return (np.moveaxis(means, 0, 1).reshape((*batch, int(steps), 4)),
            np.moveaxis(covs, 0, 1).reshape((*batch, int(steps), 4, 4)))


def substeps_of(step: float, dt: float) -> int:
    """Sub-steps per prediction step: the fewest with none longer than the sample time ``dt``.

    ``ceil(step / dt)``, with a step within 1e-9 of a multiple of ``dt`` taken as that
    multiple. The filters' models are Euler steps fitted and run at ``dt``; one Euler step of
    a longer ``step`` can diverge where the filter's does not: the lane-change shape that
    ``merge`` calibrates (k_y = 18.1 / s^2, k_v = 11.9 / s) grows by 1.54 per 0.25 s step,
    and settles at 0.1 s.
    """
    return max(1, int(np.ceil(step / dt - 1e-9)))


@dataclass(frozen=True)
class Prediction:
    """Predicted Gaussians of ``n`` vehicles under ``M`` models at ``H`` horizon times.

    Attributes:
        times: Horizon times ``(H,)`` [s] after now.
        weights: Model weights ``(n, M)``.
        means: ``(n, M, H, 4)``.
        covs: ``(n, M, H, 4, 4)``.
    """

    times: np.ndarray
    weights: np.ndarray
    means: np.ndarray
    covs: np.ndarray

    def mixture(self) -> tuple[np.ndarray, np.ndarray]:
        """Moments of each vehicle's mixture at each time: ``(n, H, 4)``, ``(n, H, 4, 4)``."""
        w = np.broadcast_to(self.weights[:, None, :], (*self.weights.shape[:1],
                                                        len(self.times), self.weights.shape[1]))
        return combine(w, np.moveaxis(self.means, 1, 2), np.moveaxis(self.covs, 1, 2))

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Position means ``(n, M, H, 2)`` and covariances ``(n, M, H, 2, 2)`` [m, m^2]."""
        return (self.means[..., POSITION],
                self.covs[..., POSITION, :][..., POSITION])


def _horizon_steps(bank: MMAEBank, horizon: float, step: float | None) -> tuple[float, int]:
    horizon = positive_scalar("horizon", horizon)
    step = bank.dt if step is None else positive_scalar("step", step)
    if step > horizon:
        raise ValueError(f"step must not exceed the horizon ({horizon!r} s); got {step!r}")
    return step, round(horizon / step)


def predict_constant_velocity(bank: MMAEBank, horizon: float = HORIZON,
                              step: float | None = None, tracks: np.ndarray | None = None
                              ) -> Prediction:
    """Propagate each track's combined estimate at constant velocity: no behaviors.

    The baseline with behavior identification switched off: one model per track (paper eq.
    6, ``vy`` kept), from the bank's combined estimate (eqs (4)-(5)), with the process noise of
    the bank's first model, weight 1.

    Args:
        bank: The bank.
        horizon: Prediction horizon [s].
        step: Prediction step [s]; default the bank's sampling time.
        tracks: Indices of the tracks to predict; default all.

    Returns:
        The prediction, with ``M = 1``.
    """
    step, steps = _horizon_steps(bank, horizon, step)
    rows = slice(None) if tracks is None else np.asarray(tracks, dtype=np.int64)
    x, P = bank.x[rows], bank.P[rows]
    k = substeps_of(step, bank.dt)
    means, covs = propagate(x[:, None], P[:, None], ConstantVelocity().params,
                            bank.Q[0] * (step / k / bank.dt), step, steps, k)
    return Prediction(step * np.arange(1, steps + 1), np.ones((len(x), 1)), means, covs)


def predict_bank(bank: MMAEBank, horizon: float = HORIZON, step: float | None = None,
                 tracks: np.ndarray | None = None) -> Prediction:
    """Propagate every model of every track of a bank over the horizon.

    Args:
        bank: The bank (its current posterior is the starting point).
        horizon: Prediction horizon [s].
        step: Prediction step [s]; default the bank's sampling time.
        tracks: Indices of the tracks to predict; default all.

    Returns:
        The prediction.

    Raises:
        ValueError: If the horizon or the step is not positive, or the step exceeds the
            horizon.
    """
    step, steps = _horizon_steps(bank, horizon, step)
    k = substeps_of(step, bank.dt)  # sub-steps no longer than the bank's own
    Q = bank.Q * (step / k / bank.dt)  # noise per sub-step
    rows = slice(None) if tracks is None else np.asarray(tracks, dtype=np.int64)
    means, covs = propagate(bank.model_x[rows], bank.model_P[rows], bank.model_params[rows], Q,
                            step, steps, k)
    return Prediction(step * np.arange(1, steps + 1), bank.weights[rows], means, covs)
