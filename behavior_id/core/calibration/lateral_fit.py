"""Maximum-likelihood gains and process noise of the lane-target models, from trajectories.

The lateral half of a lane-target model (:mod:`behavior_id.core.models.lane_target`, mode
``LANE_TARGET`` of :mod:`behavior_id.core.models.motion_model`) in the offset ``e = y - y_t(x)``
from its target lane's centre, with the measured offset ``z``:

    e_{k+1} = e_k + T v_k
    v_{k+1} = v_k + T (-k_y e_k - k_v v_k + beta u_k) + w_k,      w_k ~ N(0, q T)
    z_k     = e_k + n_k,                                          n_k ~ N(0, r)

``u_k = c''(s_k) vx_k^2`` [m/s^2] is the lateral acceleration of the target lane's centre line
where it bends away from the road frame's x axis (an on-ramp's S-curve); ``beta = alpha - 1``
with ``alpha`` the **curve gain**, the share of that acceleration the driver anticipates: a
driver who follows the lane exactly has ``alpha = 1``, highway-env's controller, which steers
to the lane's heading a short way ahead and then lags it, less. ``u = 0`` on lanes parallel to
the road frame, where ``alpha`` does not matter and is not fitted.

``q`` [m^2/s^3] is the process noise *per second* of the lateral velocity, the bank's
``Q_*_per_s[3]``. The stationary spread of lane keeping follows from it:
``var(v) = q / (2 k_v)`` and ``var(e) = q / (2 k_y k_v)`` (the continuous-time limit), and
``1 / k_v`` [s] is the time constant of the lateral velocity.

The log-likelihood of a set of segments is the Kalman filter's prediction-error decomposition,
``sum_k log N(z_k; e_k^-, S_k)``, summed over segments; each segment starts at its first
measurement (``e_0 = z_0``, ``v_0 = 0`` with standard deviations ``sqrt(r)`` and
:data:`PRIOR_SPEED_STD`), and that first sample only conditions. Missing samples (NaN) are
predicted through. :func:`fit_lateral` maximises it over ``(log k_y, log k_v, log q, log r)``
with L-BFGS-B (``scipy.optimize.minimize``), with ``r`` fixed when it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import minimize

#: Prior standard deviation of a segment's lateral velocity at its first sample [m/s].
PRIOR_SPEED_STD = 0.5
#: The least excitation ``sum(u^2) T`` [m^2/s^3] of the lane's lateral acceleration over which
#: the curve gain is fitted: merge-v0's on-ramp gives about 20 per vehicle that drives its
#: S-curve; a recorded map's joints, a few over a whole recording (which the fit would read
#: as drivers steering against the map's small bends).
MIN_CURVE_INPUT = 10.0
#: Bounds of the curve gain: a driver anticipates none to a little more than all of a bend.
CURVE_GAIN_BOUNDS = (0.0, 1.2)
#: Bounds of the fitted gains and noises, (low, high), in their own units.
BOUNDS = {"stiffness": (1e-3, 1e3), "damping": (1e-3, 1e3), "q": (1e-8, 1e3),
          "r": (1e-10, 1.0)}


@njit(cache=True)
def lateral_log_likelihood(z, starts, dt, k_y, k_v, q, r, u=None, beta=0.0):
    """The log-likelihood of segments ``z[starts[i]:starts[i + 1]]`` (see the module docstring).

    ``u`` (the same length as ``z``, or ``None`` for none) is the input, ``beta`` its gain.

    Returns:
        ``(log-likelihood, number of scored samples)``.
    """
    total, count = 0.0, 0
    log_2pi = math.log(2.0 * math.pi)
    for i in range(len(starts) - 1):
        lo, hi = starts[i], starts[i + 1]
        first = lo
        while first < hi and math.isnan(z[first]):
            first += 1
        if first >= hi:
            continue
        e, v = z[first], 0.0
        p00, p01, p11 = r, 0.0, PRIOR_SPEED_STD ** 2
        for k in range(first + 1, hi):
            # predict: x = F x, P = F P F' + Q, F = [[1, T], [-T k_y, 1 - T k_v]]
            a, b = -dt * k_y, 1.0 - dt * k_v
            e_new, v_new = e + dt * v, a * e + b * v
            if u is not None and not math.isnan(u[k - 1]):
                v_new += dt * beta * u[k - 1]
            m00, m01 = p00 + dt * p01, p01 + dt * p11  # F P, first row
            m10, m11 = a * p00 + b * p01, a * p01 + b * p11  # F P, second row
            p00 = m00 + dt * m01
            p01 = a * m00 + b * m01
            p11 = a * m10 + b * m11 + q * dt
            e, v = e_new, v_new
            if math.isnan(z[k]):
                continue
            s = p00 + r  # innovation variance; update with H = [1, 0]
            innovation = z[k] - e
            total += -0.5 * (log_2pi + math.log(s) + innovation * innovation / s)
            count += 1
            k0, k1 = p00 / s, p01 / s
            e, v = e + k0 * innovation, v + k1 * innovation
            p00, p01, p11 = p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01
    return total, count


@dataclass(frozen=True)
class LateralFit:
    """A fitted lateral model and what it means physically.

    Attributes:
        stiffness: ``k_y`` [1/s^2].
        damping: ``k_v`` [1/s].
        q: Process noise of the lateral velocity per second [m^2/s^3].
        r: Measurement noise variance [m^2] (fitted, or as given).
        curve_gain: ``alpha`` (1 where the lanes did not bend enough to fit it).
        log_likelihood: At the fit.
        samples: Samples scored.
        segments: Segments used.
    """

    stiffness: float
    damping: float
    q: float
    r: float
    log_likelihood: float
    samples: int
    segments: int
    curve_gain: float = 1.0

    @property
    def offset_std(self) -> float:
        """Stationary spread of the offset from the target's centre [m]: sqrt(q / 2 k_y k_v)."""
        return math.sqrt(self.q / (2.0 * self.stiffness * self.damping))

    @property
    def speed_std(self) -> float:
        """Stationary spread of the lateral velocity [m/s]: sqrt(q / 2 k_v)."""
        return math.sqrt(self.q / (2.0 * self.damping))

    @property
    def time_constant(self) -> float:
        """Time constant of the lateral velocity, 1 / k_v [s]."""
        return 1.0 / self.damping

    @property
    def period(self) -> float:
        """Undamped period of the lateral oscillation, 2 pi / sqrt(k_y) [s]."""
        return 2.0 * math.pi / math.sqrt(self.stiffness)


def _pack(segments: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    arrays = [np.asarray(s, dtype=np.float64).reshape(-1) for s in segments]
    starts = np.concatenate([[0], np.cumsum([len(a) for a in arrays])]).astype(np.int64)
    z = np.concatenate(arrays) if arrays else np.empty(0)
    return z, starts


def fit_lateral(segments: list[np.ndarray], dt: float, *, r: float | None = None,
                start: tuple[float, float, float] = (0.3, 1.0, 0.01),
                inputs: list[np.ndarray] | None = None,
                bounds: dict[str, tuple[float, float]] | None = None) -> LateralFit:
    """Maximum-likelihood ``k_y``, ``k_v``, ``q`` (and ``r``, ``alpha``) of segments of offsets.

    Args:
        segments: Measured offsets ``z`` [m] from the target lane's centre, one array per
            segment (a lane-keeping stretch, or a lane change from onset to end with the new
            lane as target), at sampling time ``dt``; NaN where not measured.
        dt: Sampling time [s].
        r: Measurement noise variance [m^2] if known; fitted otherwise.
        start: Starting ``(k_y, k_v, q)``.
        inputs: The lane's lateral acceleration ``u`` per sample [m/s^2], like ``segments``;
            the curve gain is fitted when it excites the model (:data:`MIN_CURVE_INPUT`).
        bounds: Bounds ``(low, high)`` by name (``stiffness``, ``damping``, ``q``, ``r``)
            that replace :data:`BOUNDS`' for this fit.

    Returns:
        The fit.

    Raises:
        ValueError: With fewer than 20 samples to score, or a bad ``dt`` or ``r``.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0; got {dt!r}")
    if r is not None and not (np.isfinite(r) and r > 0):
        raise ValueError(f"r must be > 0; got {r!r}")
    z, starts = _pack(segments)
    if int(np.isfinite(z).sum()) - len(segments) < 20:
        raise ValueError(f"need at least 20 samples to fit; got {int(np.isfinite(z).sum())} "
                         f"in {len(segments)} segments")
    u = None
    if inputs is not None:
        u, _ = _pack(inputs)
        if u.shape != z.shape:
            raise ValueError(f"inputs must match segments sample for sample; got {u.shape} "
                             f"and {z.shape}")
        if float(np.nansum(u * u)) * dt < MIN_CURVE_INPUT:
            u = None  # straight lanes: nothing to fit the curve gain on
    names = ["stiffness", "damping", "q"] + ([] if r is not None else ["r"])
    theta0 = np.log([*start] + ([] if r is not None else [1e-4]))
    limits = {**BOUNDS, **(bounds or {})}
    unknown = set(limits) - set(BOUNDS)
    if unknown:
        raise ValueError(f"bounds name unknown parameters {sorted(unknown)}; known: "
                         f"{sorted(BOUNDS)}")
    box = [tuple(np.log(limits[name])) for name in names]
    # the start inside the box (L-BFGS-B would clip it anyway, but say so)
    theta0 = np.clip(theta0, [b[0] for b in box], [b[1] for b in box])
    if u is not None:  # beta = alpha - 1, not in log space
        theta0 = np.append(theta0, 0.0)
        box.append((CURVE_GAIN_BOUNDS[0] - 1.0, CURVE_GAIN_BOUNDS[1] - 1.0))

    def unpack(theta: np.ndarray) -> tuple[float, float, float, float, float]:
        values = np.exp(theta[:len(names)])
        return (values[0], values[1], values[2], r if r is not None else values[3],
                float(theta[-1]) if u is not None else 0.0)

    def objective(theta: np.ndarray) -> float:
        k_y, k_v, q, r_, beta = unpack(theta)
        ll, n = lateral_log_likelihood(z, starts, dt, k_y, k_v, q, r_, u, beta)
        return -ll / max(n, 1)

    result = minimize(objective, theta0, method="L-BFGS-B", bounds=box,
                      options={"maxiter": 500, "ftol": 1e-12, "gtol": 1e-9})
    k_y, k_v, q, r_fit, beta = unpack(result.x)
    ll, n = lateral_log_likelihood(z, starts, dt, k_y, k_v, q, r_fit, u, beta)
    return LateralFit(float(k_y), float(k_v), float(q), float(r_fit), float(ll), int(n),
                      len(segments), curve_gain=1.0 + beta)


def simulate_lateral(rng: np.random.Generator, lengths: list[int], dt: float, k_y: float,
                     k_v: float, q: float, r: float, offset_std: float = 0.0,
                     inputs: list[np.ndarray] | None = None, curve_gain: float = 1.0
                     ) -> list[np.ndarray]:
    """Segments of measured offsets drawn from the model (for parameter recovery).

    Each segment starts at an offset drawn with ``offset_std`` and at rest, then follows the
    model's equations exactly (with ``inputs`` ``u`` and ``beta = curve_gain - 1``), with
    measurement noise of variance ``r``.
    """
    out = []
    beta = curve_gain - 1.0
    for i, length in enumerate(lengths):
        e, v = rng.normal(0.0, offset_std), 0.0
        truth = np.empty(length)
        u = np.zeros(length) if inputs is None else np.asarray(inputs[i], np.float64)
        for k in range(length):
            truth[k] = e
            e, v = (e + dt * v, v + dt * (-k_y * e - k_v * v + beta * u[k])
                    + rng.normal(0.0, np.sqrt(q * dt)))
        out.append(truth + rng.normal(0.0, np.sqrt(r), length))
    return out
