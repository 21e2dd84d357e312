"""The paper's risk taxonomy: horizon, expectation, fault and avoidability labels.

* **Horizon.** A conflict within the human response time (default 1.5 s; the paper says 1-2 s)
  is ``near_term``; one later within the prediction horizon is ``long_horizon``; no conflict
  within the horizon is ``none``.
* **Expectation.** A behavior is ``unexpected`` when no model of the bank explains the
  measurements, or when it breaks a rule; otherwise ``expected``. *No model explains* means the
  best model's normalised innovation squared, averaged over a window of ``W`` steps, exceeds
  the chi-square 99 % bound: under a model that fits, ``W`` times that average is chi-square
  with ``2 W`` degrees of freedom (2-D position measurements), so the bound is
  ``chi2.ppf(0.99, 2 W) / W``. The rules: stopping in a travel lane; a lane change into a gap
  that forces the follower there to brake harder than a safe bound; crossing the divider onto
  the oncoming side (for oncoming traffic, onto the ego's side).
* **Fault.** ``other`` when the other vehicle behaves unexpectedly, cuts into the ego's lane or
  closes in from behind; ``ego`` otherwise (the ego's own maneuver or closing on a leader that
  behaves as expected).
* **Avoidability**, for near-term risks: ``avoidable`` while the time to react is >= 0 (the ego
  can still brake or steer clear within its limits), ``inevitable`` once it is negative.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.stats import chi2

from behavior_id.core.argument_checks import positive_scalar

HORIZONS = ("near_term", "long_horizon", "none")
EXPECTATIONS = ("expected", "unexpected")
FAULTS = ("other", "ego")
AVOIDABILITY = ("avoidable", "inevitable", "")
_HORIZON_NAMES = np.array(HORIZONS)
#: Chi-square quantile of the "no model explains" test.
QUANTILE = 0.99


def horizon_label(time_to_conflict: np.ndarray, response_time: float = 1.5,
                  horizon: float = 5.0) -> np.ndarray:
    """``near_term``, ``long_horizon`` or ``none`` for times to conflict [s] (``inf``: none)."""
    response_time = positive_scalar("response_time", response_time)
    horizon = positive_scalar("horizon", horizon)
    if response_time > horizon:
        raise ValueError(f"response_time must not exceed the horizon ({horizon!r} s); "
                         f"got {response_time!r}")
    t = np.asarray(time_to_conflict, dtype=np.float64)
    # index 0 within the response time, 1 within the horizon, 2 beyond (response <= horizon)
    return _HORIZON_NAMES[2 - (t <= horizon).astype(np.int64) - (t <= response_time)]


def nis_bound(window: int, measurement_dim: int = 2, quantile: float = QUANTILE) -> float:
    """Bound on the window-averaged NIS: ``chi2.ppf(q, d W) / W``."""
    if not isinstance(window, int | np.integer) or window < 1:
        raise ValueError(f"window must be an integer >= 1; got {window!r}")
    return float(chi2.ppf(quantile, measurement_dim * window) / window)


def unexplained(nis: np.ndarray, quantile: float = QUANTILE, min_steps: int | None = None
                ) -> np.ndarray:
    """Whether no model explains the measurements over the window.

    Args:
        nis: NIS history ``(..., W, M)`` of the last ``W`` steps of ``M`` models; NaN steps
            (no measurement) are left out of a model's average.
        quantile: Quantile of the chi-square bound.
        min_steps: Measured steps a model needs before it can be judged (default ``W``: a
            full window, so that a new track's first innovations, from its prior, do not
            count).

    Returns:
        ``(...)``: True where the best model's average NIS exceeds its chi-square bound.
    """
    nis = np.asarray(nis, dtype=np.float64)
    if nis.ndim < 2:
        raise ValueError(f"nis must have shape (..., W, M); got {nis.shape}")
    counts = np.sum(np.isfinite(nis), axis=-2)
    sums = np.nansum(nis, axis=-2)
    need = nis.shape[-2] if min_steps is None else max(int(min_steps), 1)
    k = np.maximum(counts, 1)
    bound = _bounds(nis.shape[-2], float(quantile))[k]  # nis_bound for each count
    excess = np.where(counts >= need, sums / k - bound, -np.inf)
    return np.all(excess > 0, axis=-1)


@lru_cache(maxsize=64)
def _bounds(window: int, quantile: float) -> np.ndarray:
    """``nis_bound(k)`` for ``k = 0 .. window`` (index 0 unused), computed once per window."""
    k = np.arange(window + 1)
    out = np.full(window + 1, np.inf)
    out[1:] = chi2.ppf(quantile, 2 * k[1:]) / k[1:]
    out.setflags(write=False)
    return out


def stopped_in_travel_lane(speed: np.ndarray, in_travel_lane: np.ndarray,
                           stop_speed: float = 1.0) -> np.ndarray:
    """Rule: a vehicle slower than ``stop_speed`` [m/s] in a travel lane."""
    return (np.asarray(speed) < positive_scalar("stop_speed", stop_speed)) & np.asarray(
        in_travel_lane, bool)


def forces_hard_braking(follower_gap: np.ndarray, follower_closing: np.ndarray,
                        safe_braking: float = 3.0) -> np.ndarray:
    """Rule: a lane change into a gap whose follower must brake harder than ``safe_braking``.

    The follower, closing at ``c`` [m/s] on the gap ``g`` [m] to the entering vehicle, needs
    ``c^2 / (2 g)`` [m/s^2] to avoid it.
    """
    g = np.asarray(follower_gap, dtype=np.float64)
    c = np.maximum(np.asarray(follower_closing, dtype=np.float64), 0.0)
    need = np.divide(c ** 2, 2 * g, out=np.full(np.shape(g * c), np.inf), where=g > 0)
    return (c > 0) & (need > positive_scalar("safe_braking", safe_braking))


def crossed_divider(y: np.ndarray, vx: np.ndarray, width: np.ndarray, divider_y: float
                    ) -> np.ndarray:
    """Rule: any part of a vehicle on the far side of the divider at ``divider_y`` [m].

    The road's direction (``vx >= 0``) keeps to ``y < divider_y`` and the oncoming traffic
    (``vx < 0``) to ``y > divider_y`` (right-hand traffic: the oncoming side is +y). A vehicle
    crossed when ``y + width/2 > divider_y`` for ``vx >= 0``, ``y - width/2 < divider_y`` for
    ``vx < 0``.
    """
    y, half = np.asarray(y), 0.5 * np.asarray(width)
    return np.where(np.asarray(vx) >= 0, y + half > divider_y, y - half < divider_y)


def expectation_label(no_model_explains: np.ndarray, rule_broken: np.ndarray) -> np.ndarray:
    """``unexpected`` where no model explains or a rule is broken, else ``expected``."""
    return np.where(np.asarray(no_model_explains, bool) | np.asarray(rule_broken, bool),
                    EXPECTATIONS[1], EXPECTATIONS[0])


def fault_label(expectation: np.ndarray, cuts_in: np.ndarray, from_behind: np.ndarray
                ) -> np.ndarray:
    """``other`` when it behaves unexpectedly, cuts in or closes from behind, else ``ego``."""
    other = ((np.asarray(expectation) == EXPECTATIONS[1]) | np.asarray(cuts_in, bool)
             | np.asarray(from_behind, bool))
    return np.where(other, FAULTS[0], FAULTS[1])


def avoidability_label(horizon: np.ndarray, time_to_react: np.ndarray) -> np.ndarray:
    """``avoidable`` or ``inevitable`` for near-term risks, empty otherwise."""
    near = np.asarray(horizon) == HORIZONS[0]
    t = np.asarray(time_to_react, dtype=np.float64)
    return np.where(near, np.where(t >= 0, AVOIDABILITY[0], AVOIDABILITY[1]), AVOIDABILITY[2])
