"""The maneuver motion-model family of the paper, as one compiled transition and Jacobian.

State ``(x, vx, y, vy)`` in the ISO 8855 road frame: ``x`` [m] along the lane, ``y`` [m] to the
left, velocities in [m/s]. Every model of the family shares

    x_{k+1}  = x_k + vx_k T
    vx_{k+1} = vx_k + a_x T      (a_x = 0 for the estimator's models)
    y_{k+1}  = y_k + vy_k T

(with an acceleration ``a_x != 0`` the speed stops at zero: ``vx_{k+1} = max(vx_k + a_x T, 0)``,
which only the ego's candidate maneuvers brake and accelerate use), and differs in the lateral
velocity, chosen by a packed parameter vector
``(mode, amplitude, length, start, stiffness, damping, acceleration, slope, bend)``:

* ``mode = CARRY`` (constant velocity): ``vy_{k+1} = vy_k``.
* ``mode = SINUSOID`` or ``SINUSOID_PRINTED`` (sinusoidal lane change, paper eqs (6)-(10)):

      vy_{k+1} = A pi vx_k / (2 L) * sin(pi (x_{k+1} - start) / L)   if 0 <= x_{k+1} - start <= L
      vy_{k+1} = 0                                                   otherwise,

  with signed amplitude ``A = +w`` for a left and ``A = -w`` for a right lane change of lane width
  ``w`` [m] and maneuver length ``L`` [m]. Outside the window the maneuver has not begun or is
  over; the paper's sinusoid would reverse there.
* ``mode = LANE_TARGET`` (steering towards a target lane's centre, onset-free):

      vy_{k+1} = vy_k + T (k_y (start + amplitude - y_k) - k_v (vy_k - g vx_k) + b vx_k^2)

  with ``start`` the origin lane's centre y [m], ``amplitude`` the target's offset from it
  (``0`` keeps the lane, ``+-w`` changes lanes), stiffness ``k_y`` [1/s^2] and damping ``k_v``
  [1/s]. This is the Euler step of the second-order lateral dynamics ``e'' = -k_y e - k_v e'``
  of a proportional lane-keeping controller, in the offset ``e = y - y_t(x)`` from the target
  lane's centre (highway-env's controller has ``k_y = 1 / (tau_lat tau_head)`` and ``k_v = 1 /
  tau_head``). The target's centre may bend away from the road frame's x axis (an on-ramp):
  ``slope`` ``g = dy_t/dx`` [-] and ``bend`` ``b = d^2 y_t/dx^2`` [1/m] at the vehicle's ``x``
  (:mod:`behavior_id.core.roads.lane_map`) give ``e' = vy - g vx`` and ``y_t'' = b vx^2``; both are
  zero for lanes parallel to the x axis. Its Jacobian row is ``(0, T (k_v g + 2 b vx), -T k_y, 1 - T
  k_v)``.

The Jacobian has the form ``[[1, T, 0, 0], [0, e, 0, 0], [0, 0, 1, T], [a, b, c, d]]``, with
``e = 0`` once braking has stopped the vehicle and ``e = 1`` otherwise: only the last row
differs between the estimator's models. ``SINUSOID`` uses the exact derivative
(theta = pi (x_{k+1} - start) / L):

    a = (A / 2) (pi / L)^2 vx_k cos(theta)
    b = A pi / (2 L) * (sin(theta) + (pi vx_k T / L) cos(theta))

``SINUSOID_PRINTED`` keeps the paper's printed entries (eqs 12-13), evaluated at ``x_k``:
``a = (A/2)(pi/L)^2 vx_k cos(pi (x_k - start)/L)`` and ``b = A pi/(2L) cos(pi (x_k - start)/L)``;
that ``b`` is not the derivative. It exists for the left/right asymmetry study, as does
``SINUSOID_PRINTED_UNSHIFTED``: the printed entries of the right model (``A = -w``) for both
lane changes, as if the left model's phase shift by pi reached its motion equation but not its
Jacobian.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from behavior_id.core.argument_checks import positive_scalar
from behavior_id.core.filters.batching import broadcast_flat

#: Lateral-velocity modes of the packed parameter vector.
CARRY = 0.0
SINUSOID = 1.0
SINUSOID_PRINTED = 2.0
LANE_TARGET = 3.0
SINUSOID_PRINTED_UNSHIFTED = 4.0

#: Length of the packed parameter vector
#: ``(mode, amplitude, length, start, stiffness, damping, acceleration, slope, bend)``.
N_PARAMS = 9


# The compiled helpers take scalars only: passing arrays between compiled functions costs
# reference-count updates on every call, which tripled the cost per filter.


@njit(cache=True)
def speed_next(acceleration: float, vx: float, dt: float) -> tuple[float, float]:
    """Next speed ``vx_{k+1}`` [m/s] and its derivative ``e = d vx_{k+1} / d vx_k``."""
    if acceleration == 0.0:
        return vx, 1.0
    v = vx + acceleration * dt  # vx' = vx + a T, stopping at zero
    if v < 0.0:
        return 0.0, 0.0
    return v, 1.0


@njit(cache=True)
def lateral_velocity_next(mode: float, amplitude: float, length: float, start: float,
                          stiffness: float, damping: float, slope: float, bend: float, x: float,
                          vx: float, y: float, vy: float, dt: float) -> float:
    """Next lateral velocity ``vy_{k+1}`` [m/s] of one model (see the module docstring)."""
    if mode == CARRY:
        return vy
    if mode == LANE_TARGET:
        # vy' = vy + T (k_y (y_t - y) - k_v (vy - g vx) + b vx^2)
        return vy + dt * (stiffness * (start + amplitude - y) - damping * (vy - slope * vx)
                          + bend * vx * vx)
    u = x + vx * dt - start  # x_{k+1} - start
    if u < 0.0 or u > length:
        return 0.0
    return amplitude * math.pi * vx / (2.0 * length) * math.sin(math.pi * u / length)


@njit(cache=True)
def lateral_row(mode: float, amplitude: float, length: float, start: float, stiffness: float,
                damping: float, slope: float, bend: float, x: float, vx: float, dt: float
                ) -> tuple[float, float, float, float]:
    """Last Jacobian row ``(a, b, c, d) = d vy_{k+1} / d (x, vx, y, vy)`` of one model."""
    if mode == CARRY:
        return 0.0, 0.0, 0.0, 1.0
    if mode == LANE_TARGET:
        return 0.0, dt * (damping * slope + 2.0 * bend * vx), -dt * stiffness, 1.0 - dt * damping
    u = x + vx * dt - start
    if u < 0.0 or u > length:
        return 0.0, 0.0, 0.0, 0.0
    k = math.pi / length
    if mode == SINUSOID:
        theta = k * u
        a = 0.5 * amplitude * k * k * vx * math.cos(theta)
        b = 0.5 * amplitude * k * (math.sin(theta) + k * vx * dt * math.cos(theta))
    else:  # the paper's printed entries, eqs (12)-(13), at x_k
        phase = math.cos(k * (x - start))
        if mode == SINUSOID_PRINTED_UNSHIFTED:  # the right model's entries for both
            amplitude = -abs(amplitude)
        a = 0.5 * amplitude * k * k * vx * phase
        b = 0.5 * amplitude * k * phase
    return a, b, 0.0, 0.0


@njit(cache=True)
def transition_kernel(x: np.ndarray, p: np.ndarray, dt: float, out: np.ndarray) -> None:
    """Apply the transition to each of ``N`` states: ``x``, ``out`` (N, 4), ``p`` (N, 4)."""
    for i in range(x.shape[0]):
        px, vx, py, vy = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        out[i, 0] = px + vx * dt  # x_{k+1} = x_k + vx_k T
        out[i, 1] = speed_next(p[i, 6], vx, dt)[0]  # vx_{k+1} = vx_k + a_x T
        out[i, 2] = py + vy * dt  # y_{k+1} = y_k + vy_k T
        out[i, 3] = lateral_velocity_next(p[i, 0], p[i, 1], p[i, 2], p[i, 3], p[i, 4], p[i, 5],
                                          p[i, 7], p[i, 8], px, vx, py, vy, dt)


@njit(cache=True)
def jacobian_kernel(x: np.ndarray, p: np.ndarray, dt: float, out: np.ndarray) -> None:
    """Write the Jacobian of each of ``N`` transitions into ``out`` (N, 4, 4)."""
    for i in range(x.shape[0]):
        out[i] = 0.0
        out[i, 0, 0] = 1.0
        out[i, 0, 1] = dt
        out[i, 1, 1] = speed_next(p[i, 6], x[i, 1], dt)[1]
        out[i, 2, 2] = 1.0
        out[i, 2, 3] = dt
        a, b, c, d = lateral_row(p[i, 0], p[i, 1], p[i, 2], p[i, 3], p[i, 4], p[i, 5], p[i, 7],
                                 p[i, 8], x[i, 0], x[i, 1], dt)
        out[i, 3, 0] = a
        out[i, 3, 1] = b
        out[i, 3, 2] = c
        out[i, 3, 3] = d


def transition(x: np.ndarray, params: np.ndarray, dt: float) -> np.ndarray:
    """Propagate states one step: ``f(x)``, broadcast over leading batch axes.

    Args:
        x: States ``(..., 4)`` as ``(x [m], vx [m/s], y [m], vy [m/s])``.
        params: Packed model parameters ``(..., 9)``.
        dt: Sampling time T [s].

    Returns:
        The next states, shape ``(..., 4)``.
    """
    dt = positive_scalar("dt", dt)
    batch, flat = broadcast_flat({"x": (np.asarray(x, dtype=np.float64), (4,)),
                                  "params": (np.asarray(params, dtype=np.float64), (N_PARAMS,))})
    out = np.empty_like(flat["x"])
    transition_kernel(flat["x"], flat["params"], dt, out)
    return out.reshape((*batch, 4))


def jacobian(x: np.ndarray, params: np.ndarray, dt: float) -> np.ndarray:
    """Jacobian ``df/dx`` of the transition at ``x``, broadcast over leading batch axes.

    Args:
        x: States ``(..., 4)``.
        params: Packed model parameters ``(..., 9)``.
        dt: Sampling time T [s].

    Returns:
        The Jacobians, shape ``(..., 4, 4)``.
    """
    dt = positive_scalar("dt", dt)
    batch, flat = broadcast_flat({"x": (np.asarray(x, dtype=np.float64), (4,)),
                                  "params": (np.asarray(params, dtype=np.float64), (N_PARAMS,))})
    out = np.empty((flat["x"].shape[0], 4, 4))
    jacobian_kernel(flat["x"], flat["params"], dt, out)
    return out.reshape((*batch, 4, 4))


class MotionModel:
    """Base of the maneuver models: a name and a packed parameter vector.

    Subclasses are frozen dataclasses that define :attr:`name` and :attr:`params`; the
    transition and Jacobian come from the shared compiled kernels above.
    """

    name: str

    @property
    def params(self) -> np.ndarray:
        """Packed parameters of the model.

        ``(mode, amplitude [m], length [m], start [m], stiffness [1/s^2], damping [1/s],
        acceleration [m/s^2], slope [-], bend [1/m])``.
        """
        raise NotImplementedError

    def transition(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Propagate states ``(..., 4)`` one step of ``dt`` [s]; see :func:`transition`."""
        return transition(x, self.params, dt)

    def jacobian(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Jacobian ``(..., 4, 4)`` at states ``(..., 4)``; see :func:`jacobian`."""
        return jacobian(x, self.params, dt)
