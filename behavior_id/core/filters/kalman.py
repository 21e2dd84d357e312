"""Extended Kalman filter steps for the maneuver models, compiled and batched.

Pure functions in the style ``update(mean, cov, z) -> (mean, cov, log_lik)``: arrays in, arrays
out, broadcast over any leading batch axes (tracks, models, ...). The measurement is the
position, ``z = H x + v`` with ``H = [[1, 0, 0, 0], [0, 0, 1, 0]]`` and ``v ~ N(0, R)``.

The ``*_kernel`` functions loop over one flat batch axis and are what the bank calls on its
contiguous arrays; the wrappers broadcast and flatten for general use.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from behavior_id.core import argument_checks as check
from behavior_id.core.filters.batching import broadcast_flat
from behavior_id.core.models.motion_model import (
    N_PARAMS,
    lateral_row,
    lateral_velocity_next,
    speed_next,
)

LOG_2PI = math.log(2.0 * math.pi)


@njit(inline="always")
def transported_covariance(p00, p01, p02, p03, p11, p12, p13, p22, p23, p33, a, b, c, d, e, dt):
    """``F P F'`` for ``F = [[1, T, 0, 0], [0, e, 0, 0], [0, 0, 1, T], [a, b, c, d]]``, in scalars.

    ``P`` and the result by their upper triangles (``00 01 02 03 11 12 13 22 23 33``). Inlined
    into every predict (the unfused, fused and soa kernels), so all compute the same
    operations in the same order; each adds ``Q`` to the terms returned.
    """
    # M = F P
    m00, m01, m02, m03 = p00 + dt * p01, p01 + dt * p11, p02 + dt * p12, p03 + dt * p13
    m10, m11, m12, m13 = e * p01, e * p11, e * p12, e * p13
    m20, m21, m22, m23 = p02 + dt * p03, p12 + dt * p13, p22 + dt * p23, p23 + dt * p33
    m30 = a * p00 + b * p01 + c * p02 + d * p03
    m31 = a * p01 + b * p11 + c * p12 + d * p13
    m32 = a * p02 + b * p12 + c * p22 + d * p23
    m33 = a * p03 + b * p13 + c * p23 + d * p33
    # M F'
    return (m00 + dt * m01, e * m01, m02 + dt * m03, a * m00 + b * m01 + c * m02 + d * m03,
            e * m11, m12 + dt * m13, a * m10 + b * m11 + c * m12 + d * m13,
            m22 + dt * m23, a * m20 + b * m21 + c * m22 + d * m23,
            a * m30 + b * m31 + c * m32 + d * m33)


# Each kernel holds its equations in its own loop body over the N filters. Calling a compiled
# per-filter function with array arguments instead cost reference-count updates per call, which
# made a step 2.5 to 3 times slower.
#
# Row broadcasting: filter i uses Q[i % len(Q)] and R[i % len(R)], so a single matrix or one per
# model (filters laid out track-major, model-minor) serves every filter; and z[i // (N / len(z))],
# so one measurement row serves the M filters of a track.


@njit(cache=True)
def predict_kernel(x, P, p, Q, dt, x_out, P_out):
    """EKF predict of ``N`` filters: ``x- = f(x)``, ``P- = F P F' + Q``, ``F = df/dx`` at x.

    ``F = [[1, T, 0, 0], [0, e, 0, 0], [0, 0, 1, T], [a, b, c, d]]`` for every model of the family
    (:mod:`behavior_id.core.models.motion_model`), so ``F P F'`` is written out in scalars. ``P`` is
    taken as symmetric (its upper triangle is read) and ``Q`` is symmetrised.

    Args:
        x, P, p: (N, 4), (N, 4, 4), (N, 9).
        Q: (K, 4, 4); filter i uses ``Q[i % K]``.
        dt: Sampling time [s].
        x_out, P_out: Outputs (N, 4), (N, 4, 4); must not alias the inputs.
    """
    n_q = Q.shape[0]
    q = -1
    for i in range(x.shape[0]):
        q = q + 1 if q + 1 < n_q else 0  # q = i % n_q, without an integer division
        mode, amp, length, start, k_y, k_v = p[i, 0], p[i, 1], p[i, 2], p[i, 3], p[i, 4], p[i, 5]
        slope, bend = p[i, 7], p[i, 8]
        px, vx, py, vy = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        a, b, c, d = lateral_row(mode, amp, length, start, k_y, k_v, slope, bend, px, vx,
                                 dt)  # last row of F
        x_out[i, 0] = px + vx * dt  # x- = f(x)
        v_next, e = speed_next(p[i, 6], vx, dt)  # vx- = vx + a_x T; e = d vx- / d vx
        x_out[i, 1] = v_next
        x_out[i, 2] = py + vy * dt
        x_out[i, 3] = lateral_velocity_next(mode, amp, length, start, k_y, k_v, slope, bend, px,
                                            vx, py, vy, dt)
        p00, p01, p02, p03 = P[i, 0, 0], P[i, 0, 1], P[i, 0, 2], P[i, 0, 3]
        p11, p12, p13 = P[i, 1, 1], P[i, 1, 2], P[i, 1, 3]
        p22, p23, p33 = P[i, 2, 2], P[i, 2, 3], P[i, 3, 3]
        f = transported_covariance(p00, p01, p02, p03, p11, p12, p13, p22, p23, p33, a, b, c, d,
                                   e, dt)
        # P- = F P F' + Q (upper triangle, mirrored)
        P_out[i, 0, 0] = f[0] + Q[q, 0, 0]
        P_out[i, 1, 1] = f[4] + Q[q, 1, 1]
        P_out[i, 2, 2] = f[7] + Q[q, 2, 2]
        P_out[i, 3, 3] = f[9] + Q[q, 3, 3]
        P_out[i, 0, 1] = P_out[i, 1, 0] = f[1] + 0.5 * (Q[q, 0, 1] + Q[q, 1, 0])
        P_out[i, 0, 2] = P_out[i, 2, 0] = f[2] + 0.5 * (Q[q, 0, 2] + Q[q, 2, 0])
        P_out[i, 0, 3] = P_out[i, 3, 0] = f[3] + 0.5 * (Q[q, 0, 3] + Q[q, 3, 0])
        P_out[i, 1, 2] = P_out[i, 2, 1] = f[5] + 0.5 * (Q[q, 1, 2] + Q[q, 2, 1])
        P_out[i, 1, 3] = P_out[i, 3, 1] = f[6] + 0.5 * (Q[q, 1, 3] + Q[q, 3, 1])
        P_out[i, 2, 3] = P_out[i, 3, 2] = f[8] + 0.5 * (Q[q, 2, 3] + Q[q, 3, 2])


@njit(inline="always")
def joseph_update(x0, x1, x2, x3, p00, p01, p02, p03, p11, p12, p13, p22, p23, p33,
                  r00, r01, r11, e0, e1, log_det=True):
    """One filter's update by a position measurement with innovation ``(e0, e1)``, in scalars.

    ``P-`` is given by its upper triangle, ``R`` symmetric. Inlined into the kernels that call
    it (the bank's unfused update and the fused step), so both compute the same operations in
    the same order.

    Returns:
        ``x+`` (4 values), the upper triangle of ``P+`` (``00 01 02 03 11 12 13 22 23 33``),
        the Mahalanobis distance ``e' E^-1 e`` and ``log det E`` (``det E`` with
        ``log_det=False``: a caller that vectorises takes the ``log`` in a loop of its own).
    """
    s00, s01, s11 = p00 + r00, p02 + r01, p22 + r11  # E = H P- H' + R
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det  # E^-1, closed form for 2 x 2
    # K = P- H' E^-1
    k00 = p00 * i00 + p02 * i01
    k01 = p00 * i01 + p02 * i11
    k10 = p01 * i00 + p12 * i01
    k11 = p01 * i01 + p12 * i11
    k20 = p02 * i00 + p22 * i01
    k21 = p02 * i01 + p22 * i11
    k30 = p03 * i00 + p23 * i01
    k31 = p03 * i01 + p23 * i11
    # G = (I - K H) P-; only the entries used below
    g00 = p00 - k00 * p00 - k01 * p02
    g01 = p01 - k00 * p01 - k01 * p12
    g02 = p02 - k00 * p02 - k01 * p22
    g03 = p03 - k00 * p03 - k01 * p23
    g10 = p01 - k10 * p00 - k11 * p02
    g11 = p11 - k10 * p01 - k11 * p12
    g12 = p12 - k10 * p02 - k11 * p22
    g13 = p13 - k10 * p03 - k11 * p23
    g20 = p02 - k20 * p00 - k21 * p02
    g22 = p22 - k20 * p02 - k21 * p22
    g23 = p23 - k20 * p03 - k21 * p23
    g30 = p03 - k30 * p00 - k31 * p02
    g32 = p23 - k30 * p02 - k31 * p22
    g33 = p33 - k30 * p03 - k31 * p23
    # (K R)' rows: c_s = R k_s
    c00, c01 = r00 * k00 + r01 * k01, r01 * k00 + r11 * k01
    c10, c11 = r00 * k10 + r01 * k11, r01 * k10 + r11 * k11
    c20, c21 = r00 * k20 + r01 * k21, r01 * k20 + r11 * k21
    c30, c31 = r00 * k30 + r01 * k31, r01 * k30 + r11 * k31
    m = e0 * (i00 * e0 + i01 * e1) + e1 * (i01 * e0 + i11 * e1)  # e' E^-1 e
    return (x0 + k00 * e0 + k01 * e1, x1 + k10 * e0 + k11 * e1,  # x+ = x- + K e
            x2 + k20 * e0 + k21 * e1, x3 + k30 * e0 + k31 * e1,
            # P+ = G (I - K H)' + K R K'  (Joseph form)
            g00 - g00 * k00 - g02 * k01 + k00 * c00 + k01 * c01,
            g01 - g00 * k10 - g02 * k11 + k00 * c10 + k01 * c11,
            g02 - g00 * k20 - g02 * k21 + k00 * c20 + k01 * c21,
            g03 - g00 * k30 - g02 * k31 + k00 * c30 + k01 * c31,
            g11 - g10 * k10 - g12 * k11 + k10 * c10 + k11 * c11,
            g12 - g10 * k20 - g12 * k21 + k10 * c20 + k11 * c21,
            g13 - g10 * k30 - g12 * k31 + k10 * c30 + k11 * c31,
            g22 - g20 * k20 - g22 * k21 + k20 * c20 + k21 * c21,
            g23 - g20 * k30 - g22 * k31 + k20 * c30 + k21 * c31,
            g33 - g30 * k30 - g32 * k31 + k30 * c30 + k31 * c31,
            m, math.log(det) if log_det else det)


@njit(inline="always")
def write_update(out_x, out_P, u):
    """Write :func:`joseph_update`'s ``x+`` and ``P+`` (its first 14 values) into a row."""
    out_x[0], out_x[1], out_x[2], out_x[3] = u[0], u[1], u[2], u[3]
    out_P[0, 0], out_P[1, 1], out_P[2, 2], out_P[3, 3] = u[4], u[8], u[11], u[13]
    out_P[0, 1] = out_P[1, 0] = u[5]
    out_P[0, 2] = out_P[2, 0] = u[6]
    out_P[0, 3] = out_P[3, 0] = u[7]
    out_P[1, 2] = out_P[2, 1] = u[9]
    out_P[1, 3] = out_P[3, 1] = u[10]
    out_P[2, 3] = out_P[3, 2] = u[12]


@njit(cache=True)
def update_kernel(x, P, z, R, x_out, P_out, log_lik, nis):
    """Kalman update of ``N`` filters with a position measurement (Joseph form).

    Written out in scalars, with ``P`` taken as symmetric (its upper triangle is read) and ``R``
    symmetrised; scratch matrices on the heap made it about twice as slow.

    A measurement row containing NaN means no measurement: the prior passes through and
    ``log_lik`` and ``nis`` are NaN.

    Args:
        x, P: (N, 4), (N, 4, 4) priors.
        z: (N / r, 2); filter i uses row ``i // r``.
        R: (K, 2, 2); filter i uses ``R[i % K]``.
        x_out, P_out, log_lik, nis: Outputs (N, 4), (N, 4, 4), (N,), (N,); must not alias.
    """
    n = x.shape[0]
    per_row = n // z.shape[0]
    n_r = R.shape[0]
    k, q, in_row = 0, -1, -1
    for i in range(n):
        q = q + 1 if q + 1 < n_r else 0  # q = i % n_r and k = i // per_row, without divisions
        in_row += 1
        if in_row == per_row:
            k, in_row = k + 1, 0
        if math.isnan(z[k, 0]) or math.isnan(z[k, 1]):
            for r in range(4):
                x_out[i, r] = x[i, r]
                for s in range(4):
                    P_out[i, r, s] = P[i, r, s]
            log_lik[i] = math.nan
            nis[i] = math.nan
            continue
        p00, p01, p02, p03 = P[i, 0, 0], P[i, 0, 1], P[i, 0, 2], P[i, 0, 3]
        p11, p12, p13 = P[i, 1, 1], P[i, 1, 2], P[i, 1, 3]
        p22, p23, p33 = P[i, 2, 2], P[i, 2, 3], P[i, 3, 3]
        r00, r01, r11 = R[q, 0, 0], 0.5 * (R[q, 0, 1] + R[q, 1, 0]), R[q, 1, 1]
        e0 = z[k, 0] - x[i, 0]  # innovation e = z - H x-
        e1 = z[k, 1] - x[i, 2]
        u = joseph_update(x[i, 0], x[i, 1], x[i, 2], x[i, 3], p00, p01, p02, p03, p11, p12,
                          p13, p22, p23, p33, r00, r01, r11, e0, e1)
        write_update(x_out[i], P_out[i], u)
        nis[i] = u[14]
        log_lik[i] = -0.5 * (u[14] + u[15] + 2.0 * LOG_2PI)  # log N(e; 0, E)


@njit(cache=True)
def propagate_kernel(x, P, p, Q, dt, substeps, means, covs):
    """``H`` outputs of repeated EKF predicts of ``N`` filters (:func:`predict_kernel`).

    Output ``t`` holds ``f`` applied ``(t + 1) substeps`` times, each a predict of ``dt``: an
    output step of ``substeps dt``. The models' Euler steps are stable only for short steps
    (``T k_v < 2`` for a lane-target model, about), so a prediction coarser than the filters'
    sample time is made of sub-steps no longer than it, not of one long Euler step.

    Args:
        x, P, p, Q, dt: As for :func:`predict_kernel`; ``dt`` and ``Q`` are per sub-step.
        substeps: Predicts per output, >= 1.
        means, covs: Outputs (H, N, 4), (H, N, 4, 4).
    """
    cur_x, cur_P = x.copy(), P.copy()  # the state after the last predict
    nxt_x, nxt_P = np.empty_like(cur_x), np.empty_like(cur_P)
    for t in range(means.shape[0]):
        for _ in range(substeps - 1):  # x = f(x), P = F P F' + Q
            predict_kernel(cur_x, cur_P, p, Q, dt, nxt_x, nxt_P)
            cur_x, nxt_x, cur_P, nxt_P = nxt_x, cur_x, nxt_P, cur_P
        predict_kernel(cur_x, cur_P, p, Q, dt, means[t], covs[t])
        cur_x[:] = means[t]
        cur_P[:] = covs[t]


def flat_predict_inputs(x: np.ndarray, P: np.ndarray, params: np.ndarray, Q: np.ndarray
                        ) -> tuple[tuple[int, ...], dict[str, np.ndarray]]:
    """Broadcast the predict inputs over their leading axes and flatten them for the kernel.

    Returns:
        The batch shape and the flat arrays ``x``, ``P``, ``params``, ``Q``.

    Raises:
        ValueError: If a shape is wrong or the batch shapes do not broadcast.
    """
    return broadcast_flat({"x": (np.asarray(x, float), (4,)),
                           "P": (np.asarray(P, float), (4, 4)),
                           "params": (np.asarray(params, float), (N_PARAMS,)),
                           "Q": (np.asarray(Q, float), (4, 4))})


def predict(
    x: np.ndarray, P: np.ndarray, params: np.ndarray, Q: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """EKF predict, broadcast over leading batch axes.

    ``x- = f(x)``, ``P- = F P F' + Q``, ``F = df/dx`` at ``x``.

    Args:
        x: Means ``(..., 4)``.
        P: Covariances ``(..., 4, 4)``.
        params: Packed model parameters ``(..., 9)``.
        Q: Process noise covariances ``(..., 4, 4)``.
        dt: Sampling time T [s].

    Returns:
        The predicted means ``(..., 4)`` and covariances ``(..., 4, 4)``.

    Raises:
        ValueError: If dt is not a finite number > 0, or a shape is wrong.
    """
    batch, f = flat_predict_inputs(x, P, params, Q)
    x_out, P_out = np.empty_like(f["x"]), np.empty_like(f["P"])
    predict_kernel(f["x"], f["P"], f["params"], f["Q"], check.positive_scalar("dt", dt), x_out,
                   P_out)
    return x_out.reshape((*batch, 4)), P_out.reshape((*batch, 4, 4))


def update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Kalman update with a position measurement, broadcast over leading batch axes.

    ``e = z - H x``, ``E = H P H' + R``, ``K = P H' E^-1``, ``x+ = x + K e``,
    ``P+ = (I - K H) P (I - K H)' + K R K'``, ``log_lik = log N(e; 0, E)``, ``nis = e' E^-1 e``.
    A measurement row containing NaN means no measurement: the prior is kept and ``log_lik``
    and ``nis`` are NaN.

    Args:
        x: Prior means ``(..., 4)``.
        P: Prior covariances ``(..., 4, 4)``.
        z: Measured positions ``(..., 2)`` as ``(x [m], y [m])``.
        R: Measurement noise covariances ``(..., 2, 2)``.

    Returns:
        Posterior means, posterior covariances, log-likelihoods ``(...)`` and normalised
        innovations squared ``(...)``.

    Raises:
        ValueError: If R is not symmetric positive definite.
    """
    R = check.covariance("R", np.asarray(R, dtype=np.float64), definite=True)
    batch, f = broadcast_flat({"x": (np.asarray(x, float), (4,)),
                               "P": (np.asarray(P, float), (4, 4)),
                               "z": (np.asarray(z, float), (2,)),
                               "R": (np.asarray(R, float), (2, 2))})
    n = f["x"].shape[0]
    x_out, P_out = np.empty_like(f["x"]), np.empty_like(f["P"])
    log_lik, nis = np.empty(n), np.empty(n)
    update_kernel(f["x"], f["P"], f["z"], f["R"], x_out, P_out, log_lik, nis)
    return (x_out.reshape((*batch, 4)), P_out.reshape((*batch, 4, 4)),
            log_lik.reshape(batch), nis.reshape(batch))
