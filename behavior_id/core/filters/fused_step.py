"""One compiled pass per bank step: predict, update, weights and combination, track by track.

The unfused step (:mod:`.kalman`, :mod:`.mixture`) runs four kernels over the whole bank, and
each writes its results to memory for the next to read back: the priors ``x-, P-`` (written by
predict, read by update), the log-likelihoods (update -> weights) and the posteriors (update ->
combine), about 3 KB of traffic per vehicle-step where 1 KB would do. Here one loop over the
tracks does, for track ``t`` and its ``M`` models,

    x-_j = f_j(x_j),  P-_j = F_j P_j F_j' + Q_j                           (EKF predict)
    e = z - H x-_j,  E = H P-_j H' + R,  K = P-_j H' E^-1                 (update, Joseph form)
    x+_j = x-_j + K e,  P+_j = (I - K H) P-_j (I - K H)' + K R K'
    log L_j = -(e' E^-1 e + log det E + 2 log 2 pi) / 2
    log w_j <- log w_j + log L_j - logsumexp_k(log w_k + log L_k)         (eqs 1-3)
    x = sum_j w_j x+_j,  P = sum_j w_j [(x+_j - x)(x+_j - x)' + P+_j]    (eqs 4-5)

with the priors held in registers only; everything a track needs is in a few cache lines.

The arithmetic is that of the unfused kernels, operation for operation, so both give the same
numbers (the tests compare them at 1e-12): the predict and update are the same scalar
expressions (:func:`.kalman.predict_kernel`, :func:`.kalman.update_kernel`), and the weights
follow :func:`.mixture.log_weights_kernel` step by step. The one difference: the combination's
weights come from the compiled ``exp``, not ``np.exp``, which may differ in the last bit. Where
the logsumexp check has already taken ``exp(log w+_j)`` (classic MMAE, no huge ``|top|``), that
value is the weight, so the step takes 6 ``exp`` per track of 3 models instead of 9. Sharing one
``sin`` between a sinusoid's transition (``sin(pi u / L)``) and its Jacobian row
(``sin((pi / L) u)``), one division per inverse, or the weights in linear space would save more
but change the last digits, and with them the committed results of the demo.

The pass also checks the rows of ``z`` (finite, or all NaN for no measurement) and returns the
count of bad ones, so a valid ``z`` costs no pass of its own.

Tracks are independent (no sum of floats runs across tracks), so :func:`bank_step_parallel`
splits them over threads with ``prange`` and returns exactly the serial kernel's numbers.
"""

from __future__ import annotations

import math

from numba import njit, prange

from behavior_id.core.filters import threading_layer  # noqa: F401 - sets numba's threading layer
from behavior_id.core.filters.kalman import (
    LOG_2PI,
    joseph_update,
    transported_covariance,
    write_update,
)
from behavior_id.core.models.motion_model import lateral_row, lateral_velocity_next, speed_next


@njit(inline="always")
def _track_step(t, x, P, log_w, p, Q, R, z, dt, floor, shrink, log_floor, x_out, P_out,
                log_w_out, log_lik, nis, x_mix, P_mix, w):
    """Advance track ``t`` of the bank (see :func:`bank_step`); inlined into both loops.

    Inlined in numba's IR, so no arrays are passed through a call (a call with array
    arguments costs reference-count updates, :mod:`.kalman`).
    """
    m = x.shape[1]
    n_q = Q.shape[0]
    z0, z1 = z[t, 0], z[t, 1]
    missing = math.isnan(z0) or math.isnan(z1)
    # a row must be finite or all NaN; the caller raises on a bad one, outputs unused
    bad = math.isnan(z0) != math.isnan(z1) or math.isinf(z0) or math.isinf(z1)
    r00, r01, r11 = R[0, 0], 0.5 * (R[0, 1] + R[1, 0]), R[1, 1]
    for j in range(m):
        q = j if n_q > 1 else 0  # Q[j % K] for K = 1 or M, without a division
        mode, amp, length, start, k_y, k_v = (p[t, j, 0], p[t, j, 1], p[t, j, 2], p[t, j, 3],
                                              p[t, j, 4], p[t, j, 5])
        slope, bend = p[t, j, 7], p[t, j, 8]
        px, vx, py, vy = x[t, j, 0], x[t, j, 1], x[t, j, 2], x[t, j, 3]
        # -- predict: x- = f(x), P- = F P F' + Q (as predict_kernel) --------------------------
        a, b, c, d = lateral_row(mode, amp, length, start, k_y, k_v, slope, bend, px, vx, dt)
        x0 = px + vx * dt
        x1, e = speed_next(p[t, j, 6], vx, dt)
        x2 = py + vy * dt
        x3 = lateral_velocity_next(mode, amp, length, start, k_y, k_v, slope, bend, px, vx, py,
                                   vy, dt)
        p00, p01, p02, p03 = P[t, j, 0, 0], P[t, j, 0, 1], P[t, j, 0, 2], P[t, j, 0, 3]
        p11, p12, p13 = P[t, j, 1, 1], P[t, j, 1, 2], P[t, j, 1, 3]
        p22, p23, p33 = P[t, j, 2, 2], P[t, j, 2, 3], P[t, j, 3, 3]
        f = transported_covariance(p00, p01, p02, p03, p11, p12, p13, p22, p23, p33, a, b, c, d,
                                   e, dt)
        p00 = f[0] + Q[q, 0, 0]  # the prior P- = F P F' + Q, in registers from here on
        p11 = f[4] + Q[q, 1, 1]
        p22 = f[7] + Q[q, 2, 2]
        p33 = f[9] + Q[q, 3, 3]
        p01 = f[1] + 0.5 * (Q[q, 0, 1] + Q[q, 1, 0])
        p02 = f[2] + 0.5 * (Q[q, 0, 2] + Q[q, 2, 0])
        p03 = f[3] + 0.5 * (Q[q, 0, 3] + Q[q, 3, 0])
        p12 = f[5] + 0.5 * (Q[q, 1, 2] + Q[q, 2, 1])
        p13 = f[6] + 0.5 * (Q[q, 1, 3] + Q[q, 3, 1])
        p23 = f[8] + 0.5 * (Q[q, 2, 3] + Q[q, 3, 2])
        if missing:  # no measurement: the prior is the posterior
            write_update(x_out[t, j], P_out[t, j], (x0, x1, x2, x3, p00, p01, p02, p03, p11,
                                                     p12, p13, p22, p23, p33))
            log_lik[t, j] = math.nan
            nis[t, j] = math.nan
            continue
        # -- update, Joseph form (as update_kernel) --------------------------------------------
        e0 = z0 - x0  # e = z - H x-
        e1 = z1 - x2
        u = joseph_update(x0, x1, x2, x3, p00, p01, p02, p03, p11, p12, p13, p22, p23, p33,
                          r00, r01, r11, e0, e1)
        write_update(x_out[t, j], P_out[t, j], u)
        nis[t, j] = u[14]
        log_lik[t, j] = -0.5 * (u[14] + u[15] + 2.0 * LOG_2PI)
    # -- log-weights, eqs (1)-(3) (as log_weights_kernel), and the weights w = exp(log w) ------
    # The check's exp(u_j - lse) is exp(log w+_j) itself in the common case (classic MMAE, no
    # huge |top|), so it is kept as the combination's weight instead of taken again.
    top = -math.inf
    for j in range(m):
        term = log_w[t, j] + log_lik[t, j]
        missing |= math.isnan(term)  # numba's max() does not propagate NaN: test it
        top = max(top, term)
    if missing or top == -math.inf:  # no measurement or no usable information: prior kept
        for j in range(m):
            log_w_out[t, j] = log_w[t, j]
            w[t, j] = math.exp(log_w[t, j])
    else:
        total = 0.0
        for j in range(m):
            total += math.exp(log_w[t, j] + log_lik[t, j] - top)
        log_total = math.log(total)
        lse = top + log_total  # logsumexp
        check = 0.0
        for j in range(m):
            w[t, j] = math.exp(log_w[t, j] + log_lik[t, j] - lse)
            check += w[t, j]
        stable = abs(check - 1.0) > 1e-12  # |top| huge: subtract in two steps
        for j in range(m):
            if stable:
                post = (log_w[t, j] + log_lik[t, j] - top) - log_total
            else:
                post = log_w[t, j] + log_lik[t, j] - lse
            if floor > 0.0:  # log(floor + (1 - M floor) w) = logaddexp(log floor, shrink + log w)
                b = shrink + post
                hi = max(log_floor, b)
                post = hi + math.log1p(math.exp(-abs(log_floor - b)))
            log_w_out[t, j] = post
            if stable or floor > 0.0:
                w[t, j] = math.exp(post)
    # -- combination, eqs (4)-(5) (as combine_kernel) -----------------------------------------
    s0 = s1 = s2 = s3 = 0.0  # x = sum_j w_j x+_j
    for j in range(m):
        s0 += w[t, j] * x_out[t, j, 0]
        s1 += w[t, j] * x_out[t, j, 1]
        s2 += w[t, j] * x_out[t, j, 2]
        s3 += w[t, j] * x_out[t, j, 3]
    x_mix[t, 0], x_mix[t, 1], x_mix[t, 2], x_mix[t, 3] = s0, s1, s2, s3
    c00 = c01 = c02 = c03 = c11 = c12 = c13 = c22 = c23 = c33 = 0.0
    for j in range(m):  # P = sum_j w_j [(x+_j - x)(x+_j - x)' + P+_j]
        wj = w[t, j]
        d0, d1 = x_out[t, j, 0] - s0, x_out[t, j, 1] - s1
        d2, d3 = x_out[t, j, 2] - s2, x_out[t, j, 3] - s3
        c00 += wj * (d0 * d0 + P_out[t, j, 0, 0])
        c01 += wj * (d0 * d1 + P_out[t, j, 0, 1])
        c02 += wj * (d0 * d2 + P_out[t, j, 0, 2])
        c03 += wj * (d0 * d3 + P_out[t, j, 0, 3])
        c11 += wj * (d1 * d1 + P_out[t, j, 1, 1])
        c12 += wj * (d1 * d2 + P_out[t, j, 1, 2])
        c13 += wj * (d1 * d3 + P_out[t, j, 1, 3])
        c22 += wj * (d2 * d2 + P_out[t, j, 2, 2])
        c23 += wj * (d2 * d3 + P_out[t, j, 2, 3])
        c33 += wj * (d3 * d3 + P_out[t, j, 3, 3])
    P_mix[t, 0, 0], P_mix[t, 1, 1], P_mix[t, 2, 2], P_mix[t, 3, 3] = c00, c11, c22, c33
    P_mix[t, 0, 1] = P_mix[t, 1, 0] = c01
    P_mix[t, 0, 2] = P_mix[t, 2, 0] = c02
    P_mix[t, 0, 3] = P_mix[t, 3, 0] = c03
    P_mix[t, 1, 2] = P_mix[t, 2, 1] = c12
    P_mix[t, 1, 3] = P_mix[t, 3, 1] = c13
    P_mix[t, 2, 3] = P_mix[t, 3, 2] = c23
    return 1 if bad else 0


@njit(inline="always")
def _floor_terms(m, floor):
    """``log(1 - M floor)`` and ``log floor`` (``-inf`` without a floor), once per step."""
    return math.log1p(-m * floor), math.log(floor) if floor > 0.0 else -math.inf


@njit(cache=True)
def bank_step(x, P, log_w, p, Q, R, z, dt, floor, x_out, P_out, log_w_out, log_lik, nis, x_mix,
              P_mix, w):
    """One MMAE step of ``n`` tracks of ``M`` models (module docstring), serially.

    Args:
        x, P, log_w, p: State (n, M, 4), (n, M, 4, 4), (n, M) and parameters (n, M, 9).
        Q: (K, 4, 4); model j uses ``Q[j % K]``.
        R: (2, 2).
        z: (n, 2) measurements; a row with a NaN means none.
        dt, floor: Sampling time [s] and weight floor in ``[0, 1/M)``.
        x_out, P_out, log_w_out, log_lik, nis, x_mix, P_mix: Outputs (n, M, 4), (n, M, 4, 4),
            (n, M), (n, M), (n, M), (n, 4), (n, 4, 4); must not alias the inputs.
        w: Scratch (n, M): the weights ``exp(log_w_out)`` the combination used.

    Returns:
        The number of rows of ``z`` that are neither finite nor all NaN (then the outputs
        are meaningless); checking them here spares the step a pass over ``z``.
    """
    shrink, log_floor = _floor_terms(x.shape[1], floor)
    n_bad = 0
    for t in range(x.shape[0]):
        n_bad += _track_step(t, x, P, log_w, p, Q, R, z, dt, floor, shrink, log_floor, x_out, P_out,
                    log_w_out, log_lik, nis, x_mix, P_mix, w)
    return n_bad


@njit(cache=True, parallel=True)
def bank_step_parallel(x, P, log_w, p, Q, R, z, dt, floor, x_out, P_out, log_w_out, log_lik,
                       nis, x_mix, P_mix, w):
    """:func:`bank_step` with the tracks split over numba's threads (same numbers).

    The only sum across tracks is the count of bad rows, an integer.
    """
    shrink, log_floor = _floor_terms(x.shape[1], floor)
    n_bad = 0
    for t in prange(x.shape[0]):
        n_bad += _track_step(t, x, P, log_w, p, Q, R, z, dt, floor, shrink, log_floor, x_out, P_out,
                    log_w_out, log_lik, nis, x_mix, P_mix, w)
    return n_bad
