"""Re-anchoring of the lane-change hypotheses, for onsets the bank is not told.

The paper's lane-change models are anchored at a known start ``x_s``: the sinusoid
``y(dx) = +-(w/2)(1 - cos(pi dx / L))`` (relative to the origin lane's centre) says where the
vehicle is laterally ``dx = x - x_s`` metres into the maneuver. In traffic the onset is unknown.
Two rules, applied after every bank step, make the hypotheses fit whenever a lane change starts:

1. **Dormant hypotheses follow the vehicle.** While a lane-change model's weight is below
   ``dormant_weight``, its start is re-anchored every step at the phase that its sinusoid would
   have reached, given the estimated lateral displacement ``d`` from the nearest lane centre
   towards that model's side: ``dx = (L / pi) arccos(1 - 2 d / w)`` for ``0 <= d <= w/2``, so
   ``x_s = x - dx``. Only the displacement beyond ``noise_margin`` standard deviations of the
   estimate counts, so that a vehicle driving centred, noise and all, gives ``d = 0``: "a lane
   change that starts now". Once the model's weight passes ``dormant_weight`` its anchor is
   kept, and the sinusoid runs through the maneuver's second half.
2. **A finished lane change hands back to straight.** When the estimate has travelled past the
   hypothesis' end (``x - x_s > L``), the maneuver is over: its weight above ``restart_weight``
   moves to the straight (constant-velocity) model, and it is re-anchored by rule 1.

Assumptions: lanes are straight in the road frame, of width ``lane_width``, with centres at
integer multiples of ``lane_width`` (the observer's road frame puts a lane centre at y = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import positive_scalar, real_number
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.motion_model import CARRY


@dataclass(frozen=True)
class LaneAnchoring:
    """The re-anchoring rules above.

    Attributes:
        lane_width: Lane width w [m]; lane centres lie at integer multiples of it.
        dormant_weight: A lane-change model below this weight is re-anchored every step.
        restart_weight: Weight a finished lane-change model keeps (the rest goes to straight).
        noise_margin: Displacement ignored, in standard deviations of the lateral estimate.
    """

    lane_width: float
    dormant_weight: float = 0.1
    restart_weight: float = 1e-3
    noise_margin: float = 2.0

    def __post_init__(self) -> None:
        positive_scalar("lane_width", self.lane_width)
        for name in ("dormant_weight", "restart_weight"):
            value = real_number(name, getattr(self, name))
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name} must be in (0, 1); got {value!r}")
        if real_number("noise_margin", self.noise_margin) < 0:
            raise ValueError(f"noise_margin must be >= 0; got {self.noise_margin!r}")

    def birth_anchors(self, x0: np.ndarray) -> np.ndarray:
        """Starts ``(k,)`` [m] of new tracks at states ``x0`` ``(k, 4)``: their position."""
        return np.asarray(x0)[:, 0].copy()

    def update(self, params: np.ndarray, x: np.ndarray, P: np.ndarray, log_w: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Apply both rules.

        Args:
            params: Packed model parameters per track and model ``(n, M, 9)``.
            x: Combined state estimates ``(n, 4)``.
            P: Their covariances ``(n, 4, 4)``.
            log_w: Normalised log-weights ``(n, M)``.

        Returns:
            The new starts ``(n, M)`` [m] and log-weights ``(n, M)``.
        """
        mode, amplitude, length, start = np.moveaxis(params[..., :4], -1, 0)
        lane_change = mode != CARRY
        px, py = x[:, :1], x[:, 2:3]
        w = np.exp(log_w)
        new_log_w = np.array(log_w, dtype=np.float64)
        # rule 2: finished maneuvers hand their weight back to straight
        over = lane_change & (px - start > length)
        straight = np.flatnonzero(~lane_change[0])
        if straight.size and over.any():
            moved = np.where(over, np.maximum(w - self.restart_weight, 0.0), 0.0)
            w = w - moved
            w[:, straight[0]] += moved.sum(axis=1)
            # only the weights that changed leave log space (tiny ones would underflow to 0)
            changed = moved > 0
            changed[:, straight[0]] |= changed.any(axis=1)
            new_log_w[changed] = np.log(w[changed])
        # rule 1: dormant (or finished) hypotheses are anchored at the phase of the displacement
        width = np.abs(amplitude)
        centre = self.lane_width * np.round(py / self.lane_width)
        margin = self.noise_margin * np.sqrt(np.maximum(P[:, 2:3, 2], 0.0))
        d = np.clip(np.sign(amplitude) * (py - centre) - margin, 0.0, width / 2)
        ratio = np.divide(2.0 * d, width, out=np.zeros_like(d), where=width > 0)
        dx = length / np.pi * np.arccos(1.0 - ratio)
        redo = lane_change & (over | (w < self.dormant_weight))
        starts = np.where(redo, px - dx, start)
        return starts, new_log_w

    def apply(self, bank: MMAEBank) -> None:
        """Apply :meth:`update` to a bank in place (its starts and weights)."""
        if bank.n_tracks == 0:
            return
        starts, log_w = self.update(bank.model_params, bank.x, bank.P, bank.log_weights)
        bank.set_starts(starts)
        bank.set_log_weights(log_w)
