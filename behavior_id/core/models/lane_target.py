"""Onset-free maneuver model: steering towards the centre of a target lane.

A driver (or highway-env's controller) who keeps or changes lanes steers the lateral position
towards the target lane's centre ``y_t`` with second-order dynamics

    y'' = k_y (y_t - y) - k_v y',

discretised with the family's Euler step (:mod:`.motion_model`, mode ``LANE_TARGET``):

    y_{k+1}  = y_k + vy_k T
    vy_{k+1} = vy_k + T (k_y (y_t - y_k) - k_v vy_k),    y_t = centre + offset,

for a target lane parallel to the road frame's x axis; for one that bends away from it the
model follows the lane's slope and bend (:mod:`.motion_model`).

Unlike the sinusoid, the model needs no onset: whenever the target lane changes, the vehicle's
lateral acceleration towards it is what the model predicts from that step on, and it settles
in the target lane instead of reversing. ``centre`` is the origin lane's centre, kept per
track by :mod:`behavior_id.core.tracking.lane_reference`; ``offset`` is ``0`` (keep the lane),
``+w`` (left) or ``-w`` (right) in the ISO 8855 frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import real_number
from behavior_id.core.models.motion_model import LANE_TARGET, MotionModel

TARGETS = ("straight", "left", "right")


@dataclass(frozen=True)
class LaneTarget(MotionModel):
    """Steering towards the origin lane (``straight``) or its left or right neighbour.

    Attributes:
        target: ``"straight"``, ``"left"`` or ``"right"``.
        lane_width: Lane width w [m], >= 0.
        stiffness: Lateral position gain k_y [1/s^2], > 0.
        damping: Lateral velocity gain k_v [1/s], >= 0.
        centre: Origin lane's centre y [m].
        acceleration: Longitudinal acceleration a_x [m/s^2] (0 for the estimator's models;
            the ego's candidate maneuvers brake and accelerate use it, stopping at zero speed).
    """

    target: str
    lane_width: float
    stiffness: float
    damping: float
    centre: float = 0.0
    acceleration: float = 0.0

    def __post_init__(self) -> None:
        if self.target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}; got {self.target!r}")
        if real_number("lane_width", self.lane_width) < 0.0:
            raise ValueError(f"lane_width must be >= 0; got {self.lane_width!r}")
        if real_number("stiffness", self.stiffness) <= 0.0:
            raise ValueError(f"stiffness must be > 0; got {self.stiffness!r}")
        if real_number("damping", self.damping) < 0.0:
            raise ValueError(f"damping must be >= 0; got {self.damping!r}")
        real_number("centre", self.centre)
        real_number("acceleration", self.acceleration)

    @property
    def name(self) -> str:  # type: ignore[override]
        """``"straight"``, ``"left"`` or ``"right"``."""
        return self.target

    @property
    def offset(self) -> float:
        """Target lane's offset from the origin lane's centre [m]."""
        return {"straight": 0.0, "left": 1.0, "right": -1.0}[self.target] * self.lane_width

    @property
    def params(self) -> np.ndarray:
        """Packed parameters ``(LANE_TARGET, offset, 1, centre, k_y, k_v, a_x, 0, 0)``.

        The lanes are parallel to the road frame's x axis here (slope and bend 0); the lane
        rule (:mod:`behavior_id.core.tracking.lane_reference`) sets both per track from the lane
        map.
        """
        return np.array([LANE_TARGET, self.offset, 1.0, float(self.centre),
                         float(self.stiffness), float(self.damping), float(self.acceleration),
                         0.0, 0.0])


def fit_gains(offset: np.ndarray, y: np.ndarray, dt: float) -> tuple[float, float, float]:
    """Least-squares gains of the model from sampled lateral positions.

    With ``vy_k = (y_{k+1} - y_k) / T`` and ``a_k = (vy_{k+1} - vy_k) / T``, the model says
    ``a_k = -k_y e_k - k_v vy_k``, ``e_k = y_k - y_t`` the offset from the target's centre.
    The fit is ordinary least squares over all rows (:func:`numpy.linalg.lstsq`).

    Args:
        offset: Offsets ``e`` [m] from the target lane's centre, one array ``(T_i,)`` per
            maneuver, or a list of them.
        y: Lateral positions [m], same layout.
        dt: Sampling time T [s].

    Returns:
        ``(k_y [1/s^2], k_v [1/s], residual std [m/s^2])``.

    Raises:
        ValueError: If fewer than 3 rows can be formed or the shapes disagree.
    """
    offsets = [np.asarray(offset, float)] if np.ndim(offset[0]) == 0 else offset
    ys = [np.asarray(y, float)] if np.ndim(y[0]) == 0 else y
    rows, rhs = [], []
    for e, yy in zip(offsets, ys, strict=True):
        e, yy = np.asarray(e, float), np.asarray(yy, float)
        if e.shape != yy.shape:
            raise ValueError(f"offset and y must have equal shapes; got {e.shape}, {yy.shape}")
        vy = np.diff(yy) / dt
        accel = np.diff(vy) / dt
        rows.append(np.column_stack([-e[:-2], -vy[:-1]]))
        rhs.append(accel)
    a, b = np.concatenate(rows), np.concatenate(rhs)
    if len(b) < 3:
        raise ValueError(f"need at least 3 acceleration samples to fit; got {len(b)}")
    (k_y, k_v), *_ = np.linalg.lstsq(a, b, rcond=None)
    return float(k_y), float(k_v), float(np.std(b - a @ np.array([k_y, k_v])))
