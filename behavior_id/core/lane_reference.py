"""The origin lane of the lane-target models, kept per track.

The :mod:`.lane_target` models steer towards the origin lane's centre or its neighbours. The
origin lane is where the vehicle is settled: a track is born in the lane whose centre is
nearest to its first measurement, and it moves to another lane once its estimate is past the
boundary and has arrived: within ``settle_fraction`` lane widths of that lane's centre (the
simulator's own "end of a lane change", :mod:`.lane_change_events`), or no longer moving
towards it (a vehicle that turns back before settling has changed lanes twice). Crossing the
boundary alone does not move it, so the lane-change model keeps explaining the second half of
the maneuver. When the origin
moves, the maneuver is over: every filter of the track restarts from the combined estimate
(the lane-keeping filter lagged the vehicle through the maneuver), and the lane-change weights
above ``restart_weight`` go to straight.

Dormant hypotheses, those below ``dormant_weight``, restart from the combined estimate every
step (:meth:`MMAEBank.restart_models`). Each step they then ask "does a lane change start
now?", instead of carrying a filter that a wrong model has pulled away from the vehicle: the
onset-free counterpart of IMM's mixing, without its mode-transition matrix.

The lane geometry is assumed as in :mod:`.lane_anchoring`: straight lanes of one width, centred
at its integer multiples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import positive_scalar, real_number
from behavior_id.core.mmae_bank import MMAEBank


@dataclass(frozen=True)
class LaneReference:
    """The origin-lane rule above.

    Attributes:
        lane_width: Lane width w [m]; lane centres lie at integer multiples of it.
        settle_fraction: Distance from a new lane's centre at which the origin moves there
            [lane widths], in (0, 0.5).
        restart_weight: Weight a lane-change model keeps when its maneuver is over.
        dormant_weight: Filters below this weight restart every step (0: never).
        noise_margin: Lateral velocity away from the new lane that counts as turning back
            [standard deviations of the estimate].
    """

    lane_width: float
    settle_fraction: float = 0.05
    restart_weight: float = 1e-3
    dormant_weight: float = 0.0
    noise_margin: float = 2.0

    def __post_init__(self) -> None:
        positive_scalar("lane_width", self.lane_width)
        if not 0.0 < real_number("settle_fraction", self.settle_fraction) < 0.5:
            raise ValueError(f"settle_fraction must be in (0, 0.5); got {self.settle_fraction!r}")
        if not 0.0 < real_number("restart_weight", self.restart_weight) < 1.0:
            raise ValueError(f"restart_weight must be in (0, 1); got {self.restart_weight!r}")
        if not 0.0 <= real_number("dormant_weight", self.dormant_weight) < 1.0:
            raise ValueError(f"dormant_weight must be in [0, 1); got {self.dormant_weight!r}")
        if real_number("noise_margin", self.noise_margin) < 0:
            raise ValueError(f"noise_margin must be >= 0; got {self.noise_margin!r}")

    def nearest_centre(self, y: np.ndarray) -> np.ndarray:
        """Centre y [m] of the lane nearest to each lateral position ``y`` [m]."""
        return self.lane_width * np.round(np.asarray(y, dtype=np.float64) / self.lane_width)

    def birth_anchors(self, x0: np.ndarray) -> np.ndarray:
        """Origin-lane centres ``(k,)`` [m] of new tracks at states ``x0`` ``(k, 4)``."""
        return self.nearest_centre(np.asarray(x0)[:, 2])

    def update(self, centres: np.ndarray, x: np.ndarray, P: np.ndarray, log_w: np.ndarray,
               straight: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Apply the rule.

        Args:
            centres: Origin-lane centres per track and model ``(n, M)`` [m] (the ``start``
                parameter of the lane-target models; equal across a track's models).
            x: Combined state estimates ``(n, 4)``.
            P: Their covariances ``(n, 4, 4)``.
            log_w: Normalised log-weights ``(n, M)``.
            straight: Column of the lane-keeping model.

        Returns:
            The new centres ``(n, M)`` [m], log-weights ``(n, M)``, and the mask ``(n,)`` of
            tracks whose origin moved.
        """
        nearest = self.nearest_centre(x[:, 2])
        past = np.abs(nearest - centres[:, straight]) > 0.5 * self.lane_width
        settled = np.abs(x[:, 2] - nearest) <= self.settle_fraction * self.lane_width
        # no longer moving towards the centre, beyond the estimate's noise
        towards = np.sign(nearest - x[:, 2]) * x[:, 3]
        turned = towards < -self.noise_margin * np.sqrt(np.maximum(P[:, 3, 3], 0.0))
        moved = past & (settled | turned)
        new_centres = np.where(moved[:, None], nearest[:, None], centres)
        new_log_w = np.array(log_w, dtype=np.float64)
        if moved.any():
            w = np.exp(log_w[moved])
            others = np.arange(w.shape[1]) != straight
            give = np.where(others, np.maximum(w - self.restart_weight, 0.0), 0.0)
            w = w - give
            w[:, straight] += give.sum(axis=1)
            new_log_w[moved] = np.log(np.maximum(w, np.finfo(float).tiny))
        return new_centres, new_log_w, moved

    def apply(self, bank: MMAEBank) -> None:
        """Apply :meth:`update` and the restarts to a bank in place."""
        if bank.n_tracks == 0:
            return
        centres, log_w, moved = self.update(bank.starts, bank.x, bank.P, bank.log_weights)
        if moved.any():
            bank.set_starts(centres)
            bank.restart_models(np.repeat(moved[:, None], bank.n_models, axis=1))
            bank.set_log_weights(log_w)
        if self.dormant_weight > 0:
            bank.restart_models(bank.weights < self.dormant_weight)
