"""Surrogate safety metrics of an (ego, other) pair at constant velocity, in the road frame.

States are ``(x, vx, y, vy)`` [m, m/s] in the ISO 8855 road frame. Vehicles are rectangles
aligned with the lane, of length ``L`` and width ``W`` [m]. With ``dx = x_o - x_e``,

    gap g = |dx| - (L_e + L_o) / 2                (bumper to bumper)
    lateral overlap: |y_o - y_e| < (W_e + W_o) / 2
    closing speed c = (vx_e - vx_o) sign(dx)      (> 0 when the gap shrinks)

A closing speed below :data:`CLOSING_TOLERANCE` = 1e-6 m/s in magnitude counts as none
(``c = 0``): two vehicles at the same speed can differ by a rounding error (25 m/s minus a
float one unit in the last place away is 3.6e-15 m/s), which would otherwise read as a
collision course with a TTC of 1e16 s. At 1e-6 m/s a 1 m gap takes 11 days to close.

* **TTC** = ``g / c`` when the vehicles overlap laterally and close in (0 when they already
  touch), otherwise ``inf``.
* **Time headway** = ``g / vx_e`` for a leader ahead of the ego in its lane, otherwise ``inf``.
* **Distance to collision** = the gap ``g`` while on a collision course (finite TTC), else
  ``inf``.
* **Time to react**: the latest time from now at which the ego can still avoid the collision.
  By braking at ``b`` [m/s^2] behind a leader, it needs ``c^2 / (2 b)`` of gap, so
  ``t_brake = (g - c^2 / (2 b)) / c``. By steering at lateral acceleration ``a_y`` into a free
  lane, it needs ``t_y = sqrt(2 d / a_y)`` to remove the lateral overlap ``d``, so
  ``t_steer = TTC - t_y``. The time to react is the later of the two (``-inf`` for a way that
  is not open: braking does not help against a follower, steering needs a free lane), and
  ``inf`` off a collision course. Negative means the collision can no longer be avoided.
  Braking is no way out from oncoming traffic: against a vehicle ahead that drives towards the
  ego (``vx_o < -ONCOMING`` = -1 m/s, a margin for the noise of a stopped vehicle's estimate)
  only steering counts.
* **Time to react at a predicted conflict** (:func:`time_to_react_at`): the same with the
  conflict time ``t_c`` of a prediction in place of the TTC, for conflicts that constant
  velocity does not see (a vehicle steering into the ego's lane). Braking must start while the
  remaining distance ``c (t_c - t)`` still covers ``c^2 / (2 b)``: ``t_brake = t_c - c / (2 b)``,
  which is the formula above when ``t_c`` is the TTC. Steering needs the full clearance
  ``d = (W_e + W_o) / 2``: ``t_steer = t_c - sqrt(2 d / a_y)``.
"""

from __future__ import annotations

import numpy as np

from behavior_id.core.argument_checks import positive_scalar

#: Speed [m/s] towards the ego above which a vehicle ahead counts as oncoming.
ONCOMING = 1.0
#: Closing speeds [m/s] below this in magnitude count as zero: rounding, not closing.
CLOSING_TOLERANCE = 1e-6


def _pair(ego: np.ndarray, other: np.ndarray, ego_size: np.ndarray, other_size: np.ndarray
          ) -> tuple[np.ndarray, ...]:
    ego, other = np.asarray(ego, np.float64), np.asarray(other, np.float64)
    ego_size, other_size = np.asarray(ego_size, np.float64), np.asarray(other_size, np.float64)
    for name, value, size in (("ego", ego, 4), ("other", other, 4), ("ego_size", ego_size, 2),
                              ("other_size", other_size, 2)):
        if value.shape[-1:] != (size,):
            raise ValueError(f"{name} must have shape (..., {size}); got {value.shape}")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name} must be finite; got {value!r}")
    dx = other[..., 0] - ego[..., 0]
    gap = np.abs(dx) - 0.5 * (ego_size[..., 0] + other_size[..., 0])
    half_width = 0.5 * (ego_size[..., 1] + other_size[..., 1])
    lateral = np.abs(other[..., 2] - ego[..., 2])
    closing = (ego[..., 1] - other[..., 1]) * np.sign(dx)
    closing = np.where(np.abs(closing) < CLOSING_TOLERANCE, 0.0, closing)
    return dx, gap, half_width - lateral, closing, ego[..., 1], other[..., 1]


def time_to_collision(ego: np.ndarray, other: np.ndarray, ego_size: np.ndarray,
                      other_size: np.ndarray) -> np.ndarray:
    """TTC [s] ``(...)`` (see the module docstring); sizes are ``(length, width)`` [m]."""
    _, gap, overlap, closing, *_ = _pair(ego, other, ego_size, other_size)
    touching = (overlap > 0) & (gap <= 0)
    course = (overlap > 0) & (closing > 0)
    ttc = np.divide(np.maximum(gap, 0.0), closing, out=np.full(np.shape(gap), np.inf),
                    where=course)
    return np.where(touching, 0.0, ttc)


def time_headway(ego: np.ndarray, other: np.ndarray, ego_size: np.ndarray,
                 other_size: np.ndarray) -> np.ndarray:
    """Time headway [s] ``(...)`` of the ego behind ``other`` in its lane, else ``inf``."""
    dx, gap, overlap, _, speed, _ = _pair(ego, other, ego_size, other_size)
    leader = (dx > 0) & (overlap > 0) & (speed > 0)
    return np.divide(np.maximum(gap, 0.0), speed, out=np.full(np.shape(gap), np.inf),
                     where=leader)


def distance_to_collision(ego: np.ndarray, other: np.ndarray, ego_size: np.ndarray,
                          other_size: np.ndarray) -> np.ndarray:
    """Gap [m] ``(...)`` while on a collision course, else ``inf``."""
    _, gap, *_ = _pair(ego, other, ego_size, other_size)
    ttc = time_to_collision(ego, other, ego_size, other_size)
    return np.where(np.isfinite(ttc), np.maximum(gap, 0.0), np.inf)


def time_to_react(ego: np.ndarray, other: np.ndarray, ego_size: np.ndarray,
                  other_size: np.ndarray, max_braking: float, max_lateral_accel: float,
                  free_lane: np.ndarray | bool) -> np.ndarray:
    """Latest time [s] ``(...)`` from now to still avoid the collision (module docstring).

    Args:
        ego, other: States ``(..., 4)``.
        ego_size, other_size: ``(length, width)`` [m], ``(..., 2)``.
        max_braking: The ego's braking limit b [m/s^2], > 0.
        max_lateral_accel: The ego's lateral acceleration limit a_y [m/s^2], > 0.
        free_lane: Whether a lane beside the ego is free to steer into, ``(...)``.

    Returns:
        Time to react [s]; ``inf`` off a collision course, negative when inevitable.
    """
    b = positive_scalar("max_braking", max_braking)
    a_y = positive_scalar("max_lateral_accel", max_lateral_accel)
    dx, gap, overlap, closing, _, other_vx = _pair(ego, other, ego_size, other_size)
    ttc = time_to_collision(ego, other, ego_size, other_size)
    course = np.isfinite(ttc)
    safe_closing = np.where(closing > 0, closing, 1.0)
    return _later_way(
        (gap - closing ** 2 / (2 * b)) / safe_closing,  # braking: (g - c^2 / 2b) / c
        ttc - np.sqrt(2 * np.maximum(overlap, 0.0) / a_y),  # steering: TTC - sqrt(2 d / a_y)
        dx, closing, other_vx, free_lane, course)


def time_to_react_at(t_conflict: np.ndarray, ego: np.ndarray, other: np.ndarray,
                     ego_size: np.ndarray, other_size: np.ndarray, max_braking: float,
                     max_lateral_accel: float, free_lane: np.ndarray | bool) -> np.ndarray:
    """Latest time [s] ``(...)`` to avoid a conflict predicted at ``t_conflict`` [s].

    See the module docstring; ``inf`` where ``t_conflict`` is ``inf``.
    """
    b = positive_scalar("max_braking", max_braking)
    a_y = positive_scalar("max_lateral_accel", max_lateral_accel)
    dx, _, _, closing, _, other_vx = _pair(ego, other, ego_size, other_size)
    t_c = np.asarray(t_conflict, dtype=np.float64)
    clearance = 0.5 * (np.asarray(ego_size)[..., 1] + np.asarray(other_size)[..., 1])
    return _later_way(t_c - closing / (2 * b), t_c - np.sqrt(2 * clearance / a_y), dx,
                      closing, other_vx, free_lane, np.isfinite(t_c))


def _later_way(t_brake: np.ndarray, t_steer: np.ndarray, dx: np.ndarray, closing: np.ndarray,
               other_vx: np.ndarray, free_lane: np.ndarray | bool, course: np.ndarray
               ) -> np.ndarray:
    """The later of braking and steering, each where it is open; ``inf`` off course.

    Braking helps only behind a leader that the ego closes on and that does not come towards
    it (oncoming); steering needs a free lane.
    """
    t_brake = np.where((dx > 0) & (closing > 0) & (other_vx >= -ONCOMING), t_brake, -np.inf)
    t_steer = np.where(np.asarray(free_lane, bool), t_steer, -np.inf)
    return np.where(course, np.maximum(t_brake, t_steer), np.inf)
