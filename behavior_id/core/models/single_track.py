"""Truth from a single-track vehicle dynamics model: the paper's second stage.

The model is commonroad-vehicle-models' single-track model (``vehicle_dynamics_st``: two
translational and one rotational degree of freedom, linear tyres, load transfer from the
longitudinal acceleration), with its vehicle 2 parameters (a BMW 320i: m = 1093 kg,
I_z = 1792 kg m^2, l_f = 1.156 m, l_r = 1.423 m). We use it as published and integrate it with
``scipy.integrate.solve_ivp``; nothing of it is re-implemented here.

The maneuvers follow the paper: straight with the steering held at zero, and lane changes from a
sinusoidal steering input of period ``P``,

    delta(t) = +- A sin(2 pi t / P)   for 0 <= t <= P,   0 afterwards   (+ left, - right),

at constant speed (zero longitudinal acceleration). The amplitude A is solved for (Brent's
method) so that the lane change ends one lane width to the side. The commonroad frame has x
forward, y left and yaw counter-clockwise, which is the ISO 8855 road frame of this testbed.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from vehiclemodels.init_st import init_st
from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st

from behavior_id.core.argument_checks import positive_scalar

#: The maneuvers and the sign of their steering.
SIGNS = {"straight": 0.0, "left": 1.0, "right": -1.0}


@lru_cache(maxsize=1)
def vehicle() -> object:
    """Commonroad's vehicle 2 parameters (BMW 320i)."""
    return parameters_vehicle2()


def _integrate(amplitude: float, speed: float, period: float, times: np.ndarray
               ) -> np.ndarray:
    """Commonroad ST states ``(len(times), 7)`` for steering ``amplitude`` [rad]."""
    p = vehicle()
    omega = 2.0 * math.pi / period

    def rhs(t: float, x: np.ndarray) -> list[float]:
        rate = amplitude * omega * math.cos(omega * t) if t <= period else 0.0
        return vehicle_dynamics_st(x, [rate, 0.0], p)

    x0 = init_st([0.0, 0.0, 0.0, speed, 0.0, 0.0, 0.0])
    out = np.empty((len(times), 7))
    # two pieces: the steering rate jumps at t = P
    pieces = [(0.0, min(period, times[-1])), (period, times[-1])]
    state = np.asarray(x0, dtype=np.float64)
    for start, end in pieces:
        if end <= start:
            continue
        inside = (times >= start) & (times <= end)
        t_eval = np.union1d(times[inside], [end])
        sol = solve_ivp(rhs, (start, end), state, t_eval=t_eval, rtol=1e-10, atol=1e-12,
                        max_step=0.05)
        if not sol.success:
            raise RuntimeError(f"single-track integration failed: {sol.message}")
        out[inside] = sol.y[:, np.isin(t_eval, times[inside])].T
        state = sol.y[:, -1]
    return out


def road_frame_states(states: np.ndarray) -> np.ndarray:
    """``(x, vx, y, vy)`` [m, m/s] of commonroad ST states ``(..., 7)``.

    The velocity of the centre of gravity has speed ``v`` along the course angle
    ``psi + beta`` (yaw plus slip).
    """
    course = states[..., 4] + states[..., 6]
    return np.stack([states[..., 0], states[..., 3] * np.cos(course), states[..., 1],
                     states[..., 3] * np.sin(course)], axis=-1)


@lru_cache(maxsize=32)
def lane_change_amplitude(speed: float, period: float, lane_width: float) -> float:
    """Steering amplitude [rad] whose full sine period moves the vehicle one lane left."""
    times = np.array([0.0, period])

    def offset(amplitude: float) -> float:
        return float(_integrate(amplitude, speed, period, times)[-1, 1]) - lane_width

    return brentq(offset, 1e-6, 0.2, xtol=1e-12)


def simulate(maneuver: str, speed: float, period: float, lane_width: float, duration: float,
             dt: float) -> np.ndarray:
    """Road-frame truth ``(steps + 1, 4)`` of one maneuver, sampled every ``dt`` [s].

    Args:
        maneuver: ``straight``, ``left`` or ``right``.
        speed: Constant speed [m/s].
        period: Steering period P [s] of the lane changes.
        lane_width: Lateral offset at the end of a lane change [m].
        duration: Length of the run [s].
        dt: Sampling time [s].

    Raises:
        ValueError: On an unknown maneuver or a non-positive argument.
    """
    if maneuver not in SIGNS:
        raise ValueError(f"maneuver must be one of {tuple(SIGNS)}; got {maneuver!r}")
    for name, value in (("speed", speed), ("period", period), ("lane_width", lane_width),
                        ("duration", duration), ("dt", dt)):
        positive_scalar(name, value)
    steps = round(duration / dt)
    times = dt * np.arange(steps + 1)
    amplitude = SIGNS[maneuver] * (lane_change_amplitude(float(speed), float(period),
                                                         float(lane_width))
                                   if maneuver != "straight" else 0.0)
    return road_frame_states(_integrate(amplitude, speed, period, times))
