"""The bank step on a structure-of-arrays layout, block by block of tracks.

The array-of-structures step (:mod:`.fused_step`) walks track by track, each track's ``M``
filters one after the other, with branches on the model's mode and on the window of a lane
change. Here the per-model state lives in one buffer of ``ROWS = 17 M`` rows by ``n`` tracks
(component-major, each row contiguous over the tracks; :func:`layout`):

    rows 0 .. 4M          x_j, component c at row 4 j + c
    rows 4M .. 14M        P_j's upper triangle (00 01 02 03 11 12 13 22 23 33) at 4M + 10 j + k
    rows 14M .. 15M       log w_j
    rows 15M .. 16M       log L_j of the last step (NaN: no measurement)
    rows 16M .. 17M       NIS_j of the last step

and the combined ``x`` ``(n, 4)`` and ``P`` ``(n, 4, 4)``, eqs (4)-(5), are written into arrays
of their own, in the layout a tracker reads. A step is, per block of :data:`BLOCK` tracks (the
block's segments of the rows stay in the L2 cache), one loop over the block's tracks for each
model (its mode is the same for every track, so the loop has no branch on it), then loops over
the block for the weights and the combination. The transcendentals have loops of their own:
a sinusoid's ``sin`` and ``cos`` once each per model (``theta = (pi / L) u`` serves the
transition and the Jacobian; the unfused kernels take three), one ``log det E`` per filter, one
``exp`` per weight and one ``log`` per track. The window of a lane change and a missing
measurement are selects, and the indices over tracks are unsigned, which spares numba's test
for a negative index on every access.

LLVM does not vectorise these loops (the generated assembly has scalar ``vmulsd``, not
``vmulpd``): numba cannot mark ``src`` and ``dst`` as not aliasing, and a ``prange`` body
gets numba's ``noalias`` only when nothing in it makes or views an array, which a block's
scratch does. A version with one ``prange`` per model over all tracks did vectorise, and was
slower: its ~30 concurrent row streams over all ``n`` tracks and its thread launch per loop
cost more than the SIMD saved (measured on this project's machine, ``docs/performance.md``).
Nor are transcendentals vectorised: numba uses Intel's SVML only with an SVML-patched LLVM,
which llvmlite's wheels are not (``numba -s``: "SVML Operational: False").

Per track and model the step computes

    x-_j = f_j(x_j),  P-_j = F_j P_j F_j' + Q_j                           (EKF predict)
    e = z - H x-_j,  E = H P-_j H' + R,  K = P-_j H' E^-1                 (update, Joseph form)
    x+_j = x-_j + K e,  P+_j = (I - K H) P-_j (I - K H)' + K R K'
    log L_j = -(e' E^-1 e + log det E + 2 log 2 pi) / 2

(:func:`.kalman.joseph_update`, the same scalar update as the other kernels), and per track

    u_j = log w_j + log L_j,  top = max_j u_j,  v_j = exp(u_j - top)      (one exp per weight)
    w+_j = v_j / sum_k v_k,   log w+_j = u_j - top - log sum_k v_k        (eqs 1-3)
    with a floor f:  w+_j <- f + (1 - M f) w+_j,  log w+_j = log w+_j     (one log per weight)
    x = sum_j w+_j x+_j,  P = sum_j w+_j [(x+_j - x)(x+_j - x)' + P+_j]   (eqs 4-5)

with ``v_j = 0`` below ``exp(UNDERFLOW)`` (:data:`UNDERFLOW`). A track without a measurement,
or whose ``u`` has a NaN or is ``-inf`` everywhere, keeps its log-weights exactly, and its
weights for the combination are ``exp(log w_j - top')`` over their sum, ``top' = max_j log
w_j``.

The numbers are not bit for bit those of the unfused kernels: the weights are normalised by
one division instead of a second ``exp``, the floor is applied in linear space, and the
sinusoid's transition takes ``sin((pi / L) u)`` where the unfused one takes ``sin(pi u / L)``.
The tests compare the two at a relative 1e-10, and run the filterpy oracle tests on both.

The state is read from one buffer and written to another, never in place, so a step needs no
scratch for the priors and an array read from the bank before a step keeps its values.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from behavior_id.core.filters import fused_step  # noqa: F401 - sets numba's threading layer
from behavior_id.core.filters.kalman import LOG_2PI, joseph_update, transported_covariance
from behavior_id.core.models.motion_model import (
    CARRY,
    LANE_TARGET,
    SINUSOID,
    SINUSOID_PRINTED_UNSHIFTED,
)

#: Tracks per block: a block's segments of the buffer's rows stay in the L2 cache.
BLOCK = 512
#: Exponent below which a weight's ``exp`` is taken as 0: ``exp(-700)`` ~ 1e-304 is the last
#: normal double on the way down; below it ``exp`` takes glibc's slow underflow path and the
#: combination multiplies subnormals, each about a hundred times slower. The log-weights
#: are computed without it, so they are unchanged; the combined ``x`` and ``P`` move by less
#: than 1e-300 of a state.
UNDERFLOW = -700.0
#: Row and column of each entry of a 4 x 4 symmetric matrix's upper triangle, in order.
ROW_OF = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2, 3])
COLUMN_OF = np.array([0, 1, 2, 3, 1, 2, 3, 2, 3, 3])
#: Per-model constants in :func:`constants`: mode, length, stiffness, damping, acceleration,
#: then ``Q_j``'s symmetrised upper triangle (10).
MODEL_CONSTANTS = 15
#: Offset of the first model's constants: dt, floor, then ``R``'s ``r00, r01, r11``.
HEADER = 5


def layout(m: int) -> dict[str, slice]:
    """The buffer's row ranges for ``m`` models (module docstring)."""
    return {"x": slice(0, 4 * m), "P": slice(4 * m, 14 * m), "log_w": slice(14 * m, 15 * m),
            "log_lik": slice(15 * m, 16 * m), "nis": slice(16 * m, 17 * m)}


def rows(m: int) -> int:
    """Rows of the buffer for ``m`` models."""
    return 17 * m


#: Index of each of the 16 entries of a 4 x 4 symmetric matrix in its upper triangle.
UPPER = np.array([[0, 1, 2, 3], [1, 4, 5, 6], [2, 5, 7, 8], [3, 6, 8, 9]])
_IU = np.triu_indices(4)


def to_buffer(x: np.ndarray, P: np.ndarray, log_w: np.ndarray, log_lik: np.ndarray,
              nis: np.ndarray) -> np.ndarray:
    """The buffer of a bank given in the array-of-structures layout ``(n, M, ...)``.

    ``P``'s upper triangle is kept (the kernels read only that).
    """
    n, m = log_w.shape
    buf = np.empty((rows(m), n))
    lay = layout(m)
    buf[lay["x"]] = x.reshape(n, 4 * m).T
    buf[lay["P"]] = P[:, :, _IU[0], _IU[1]].reshape(n, 10 * m).T
    buf[lay["log_w"]] = log_w.T
    buf[lay["log_lik"]] = log_lik.T
    buf[lay["nis"]] = nis.T
    return buf


def model_x(buf: np.ndarray, m: int) -> np.ndarray:
    """Per-model means ``(n, M, 4)``: a strided view of the buffer."""
    return buf[layout(m)["x"]].reshape(m, 4, -1).transpose(2, 0, 1)


def model_P(buf: np.ndarray, m: int) -> np.ndarray:
    """Per-model covariances ``(n, M, 4, 4)``, made whole from their upper triangles (a copy)."""
    upper = buf[layout(m)["P"]].reshape(m, 10, -1)
    return np.ascontiguousarray(upper[:, UPPER].transpose(3, 0, 1, 2))


def track_rows(buf: np.ndarray, name: str, m: int) -> np.ndarray:
    """``log_w``, ``log_lik`` or ``nis`` ``(n, M)``: a strided view of the buffer."""
    return buf[layout(m)[name]].T


def track_parameters(params: np.ndarray) -> np.ndarray:
    """The per-track parameters ``(M, 4, n)``: amplitude, start, slope and bend.

    The other five (mode, length, stiffness, damping, acceleration) are the model's own, the
    same for every track (:func:`constants`).
    """
    return np.ascontiguousarray(params[:, :, [1, 3, 7, 8]].transpose(1, 2, 0))


def constants(model_params: np.ndarray, Q: np.ndarray, R: np.ndarray, dt: float,
              floor: float) -> np.ndarray:
    """The step's constants in one array (:data:`HEADER`, :data:`MODEL_CONSTANTS`).

    Args:
        model_params: The models' packed parameters ``(M, 9)``.
        Q: ``(M, 4, 4)``, symmetrised here; R: ``(2, 2)``.
        dt, floor: Sampling time [s] and weight floor.
    """
    m = model_params.shape[0]
    Qs = 0.5 * (Q + Q.transpose(0, 2, 1))
    out = np.empty(HEADER + MODEL_CONSTANTS * m)
    out[:HEADER] = dt, floor, R[0, 0], 0.5 * (R[0, 1] + R[1, 0]), R[1, 1]
    per_model = np.concatenate([model_params[:, [0, 2, 4, 5, 6]], Qs[:, _IU[0], _IU[1]]], axis=1)
    out[HEADER:] = per_model.reshape(-1)
    return out


@njit(inline="always")
def _model(c, j):
    """Model ``j``'s kind, ``lt``, ``k`` and the offset of its constants.

    Kind 0 linear, 1 sinusoid, 2 printed, 3 printed for both; ``lt`` 1 lane target, 0
    constant velocity; ``k = pi / L``.
    """
    o = HEADER + MODEL_CONSTANTS * j
    mode = c[o]
    linear = mode in (CARRY, LANE_TARGET)
    kind = 0 if linear else (1 if mode == SINUSOID else
                             (3 if mode == SINUSOID_PRINTED_UNSHIFTED else 2))
    lt = 1.0 if mode == LANE_TARGET else 0.0
    k = 0.0 if linear else math.pi / c[o + 1]
    return kind, lt, k, o


@njit(inline="always")
def _predict_update(src, dst, c, z, j, m, o, t, a, b, cc, d, x3, det, i):
    """Predict and update model ``j`` of track ``t``, given its lateral row of F and ``vy-``.

    Writes ``x+``, ``P+``, the NIS, and ``det E`` into ``det[i]`` (its ``log`` is taken in a
    loop of its own, so this one has no call). No measurement (a NaN in ``z``): the prior is
    the posterior, selected without a branch.
    """
    dt, r00, r01, r11, acc = c[0], c[2], c[3], c[4], c[o + 4]
    xr, pr = 4 * j, 4 * m + 10 * j
    px, vx, py, vy = src[xr, t], src[xr + 1, t], src[xr + 2, t], src[xr + 3, t]
    x0 = px + vx * dt  # x- = f(x)
    v = vx + acc * dt  # vx- = vx + a_x T, stopping at zero when braking
    stopped = (acc != 0.0) & (v < 0.0)
    x1 = 0.0 if stopped else v
    e = 0.0 if stopped else 1.0
    x2 = py + vy * dt
    p00, p01, p02, p03 = src[pr, t], src[pr + 1, t], src[pr + 2, t], src[pr + 3, t]
    p11, p12, p13 = src[pr + 4, t], src[pr + 5, t], src[pr + 6, t]
    p22, p23, p33 = src[pr + 7, t], src[pr + 8, t], src[pr + 9, t]
    f = transported_covariance(p00, p01, p02, p03, p11, p12, p13, p22, p23, p33, a, b, cc, d,
                               e, dt)
    # P- = F P F' + Q (Q's symmetrised upper triangle)
    p00, p01, p02, p03 = f[0] + c[o + 5], f[1] + c[o + 6], f[2] + c[o + 7], f[3] + c[o + 8]
    p11, p12, p13 = f[4] + c[o + 9], f[5] + c[o + 10], f[6] + c[o + 11]
    p22, p23, p33 = f[7] + c[o + 12], f[8] + c[o + 13], f[9] + c[o + 14]
    z0, z1 = z[t, 0], z[t, 1]
    missing = (z0 != z0) | (z1 != z1)
    up = joseph_update(x0, x1, x2, x3, p00, p01, p02, p03, p11, p12, p13, p22, p23, p33,
                       r00, r01, r11, z0 - x0, z1 - x2, False)
    dst[xr, t] = x0 if missing else up[0]
    dst[xr + 1, t] = x1 if missing else up[1]
    dst[xr + 2, t] = x2 if missing else up[2]
    dst[xr + 3, t] = x3 if missing else up[3]
    dst[pr, t] = p00 if missing else up[4]
    dst[pr + 1, t] = p01 if missing else up[5]
    dst[pr + 2, t] = p02 if missing else up[6]
    dst[pr + 3, t] = p03 if missing else up[7]
    dst[pr + 4, t] = p11 if missing else up[8]
    dst[pr + 5, t] = p12 if missing else up[9]
    dst[pr + 6, t] = p13 if missing else up[10]
    dst[pr + 7, t] = p22 if missing else up[11]
    dst[pr + 8, t] = p23 if missing else up[12]
    dst[pr + 9, t] = p33 if missing else up[13]
    dst[16 * m + j, t] = up[14]  # NIS; NaN when missing
    det[i] = up[15]  # det E


@njit(inline="always")
def _filters(src, dst, tp, c, z, j, m, t0, nb, det, sn, cs, lateral):
    """Model ``j`` of tracks ``t0 .. t0 + nb``: predict, update and log-likelihood.

    Loops of their own: the arguments of a sinusoid's ``sin`` and ``cos``, the calls, and the
    lateral row of F and ``vy-`` per track (``lateral`` ``(3, nb)``: its entries in columns
    ``x`` and ``vx``, and ``vy-``; a linear model's entries in columns ``y`` and ``vy`` are
    the same for every track). Then one loop of filters: :func:`_predict_update` is inlined
    once per block kernel, which keeps numba's compile time down.
    """
    kind, lt, k, o = _model(c, j)
    dt, length, ky, kv = c[0], c[o + 1], c[o + 2], c[o + 3]
    xr = 4 * j
    g = lt * dt  # a linear model: vy- = vy + T (k_y (y_t - y) - k_v (vy - g vx) + b vx^2)
    if kind == 0:
        for i in range(nb):  # lt = 0 (constant velocity): vy- = vy
            t = np.uint64(t0 + i)  # unsigned: no wraparound test on the index
            vx, py, vy = src[xr + 1, t], src[xr + 2, t], src[xr + 3, t]
            amp, start, slope, bend = tp[j, 0, t], tp[j, 1, t], tp[j, 2, t], tp[j, 3, t]
            lateral[0, i] = 0.0
            lateral[1, i] = g * (kv * slope + 2.0 * bend * vx)
            lateral[2, i] = vy + g * (ky * (start + amp - py) - kv * (vy - slope * vx)
                                      + bend * vx * vx)
    else:
        for i in range(nb):  # theta = (pi / L) (x- - start); the printed entries' phase at x
            t = np.uint64(t0 + i)  # unsigned: no wraparound test on the index
            px, vx, start = src[xr, t], src[xr + 1, t], tp[j, 1, t]
            sn[i] = k * (px + vx * dt - start)
            cs[i] = sn[i] if kind == 1 else k * (px - start)
        for i in range(nb):  # sin and cos once per model and track
            theta = sn[i]
            sn[i] = math.sin(theta)
            cs[i] = math.cos(cs[i])
        for i in range(nb):
            t = np.uint64(t0 + i)  # unsigned: no wraparound test on the index
            px, vx, amp, start = src[xr, t], src[xr + 1, t], tp[j, 0, t], tp[j, 1, t]
            u = px + vx * dt - start
            inside = (u >= 0.0) & (u <= length)
            half = 0.5 * amp * k
            if kind == 1:  # the exact derivative
                a = half * k * vx * cs[i]
                b = half * (sn[i] + k * vx * dt * cs[i])
            else:  # the paper's printed entries at x_k, eqs (12)-(13)
                ha = 0.5 * (-abs(amp) if kind == 3 else amp) * k
                a = ha * k * vx * cs[i]
                b = ha * cs[i]
            lateral[0, i] = a if inside else 0.0
            lateral[1, i] = b if inside else 0.0
            lateral[2, i] = half * vx * sn[i] if inside else 0.0
    cc = -g * ky if kind == 0 else 0.0
    d = 1.0 - g * kv if kind == 0 else 0.0
    for i in range(nb):
        t = np.uint64(t0 + i)  # unsigned: no wraparound test on the index
        _predict_update(src, dst, c, z, j, m, o, t, lateral[0, i], lateral[1, i], cc, d,
                        lateral[2, i], det, i)
    lr, nr = 15 * m + j, 16 * m + j
    for i in range(nb):  # log L = -(e' E^-1 e + log det E + 2 log 2 pi) / 2
        t = np.uint64(t0 + i)
        dst[lr, t] = -0.5 * (dst[nr, t] + math.log(det[i]) + 2.0 * LOG_2PI)


@njit(inline="always")
def _mix(src, dst, x_mix, P_mix, c, m, t0, nb, xs, w, top, keep, total):
    """Weights, eqs (1)-(3), and combination, eqs (4)-(5), of tracks ``t0 .. t0 + nb``.

    Writes the combined ``x`` and ``P`` into ``x_mix`` ``(n, 4)`` and ``P_mix`` ``(n, 4, 4)``.
    ``xs`` ``(4, nb)``, ``w`` ``(M, nb)``, ``top``, ``keep``, ``total`` ``(nb,)``: scratch.
    """
    floor = c[1]
    wr, lr = 14 * m, 15 * m
    for i in range(nb):
        top[i] = -math.inf
        keep[i] = 0.0
    for j in range(m):  # top = max_j u_j; a NaN (no measurement) keeps the prior
        for i in range(nb):
            t = np.uint64(t0 + i)
            u = src[wr + j, t] + dst[lr + j, t]
            keep[i] = 1.0 if u != u else keep[i]
            top[i] = u if u > top[i] else top[i]
    for i in range(nb):  # or no usable information: u = -inf everywhere
        keep[i] = 1.0 if top[i] == -math.inf else keep[i]
        top[i] = -math.inf if keep[i] != 0.0 else top[i]
    for j in range(m):  # a kept prior: top' = max_j log w_j
        for i in range(nb):
            t = np.uint64(t0 + i)
            lw = src[wr + j, t]
            top[i] = lw if (keep[i] != 0.0) & (lw > top[i]) else top[i]
    for j in range(m):  # the exponents u_j - top
        for i in range(nb):
            t = np.uint64(t0 + i)
            lw = src[wr + j, t]
            w[j, i] = (lw if keep[i] != 0.0 else lw + dst[lr + j, t]) - top[i]
    for j in range(m):  # v_j = exp(u_j - top): one exp per weight
        for i in range(nb):
            w[j, i] = math.exp(w[j, i]) if w[j, i] > UNDERFLOW else 0.0
    for i in range(nb):
        total[i] = 0.0
    for j in range(m):
        for i in range(nb):
            total[i] += w[j, i]
    shrink = 1.0 - m * floor
    for j in range(m):  # w+_j = v_j / sum v, floored: f + (1 - M f) w+_j
        for i in range(nb):
            wj = w[j, i] / total[i]
            w[j, i] = floor + shrink * wj if (floor > 0.0) & (keep[i] == 0.0) else wj
    if floor > 0.0:  # log w+_j of the floored weight
        for j in range(m):
            for i in range(nb):
                t = np.uint64(t0 + i)
                dst[wr + j, t] = math.log(w[j, i])
    else:  # log w+_j = u_j - top - log sum v
        for i in range(nb):
            total[i] = math.log(total[i])
        for j in range(m):
            for i in range(nb):
                t = np.uint64(t0 + i)
                dst[wr + j, t] = (src[wr + j, t] + dst[lr + j, t] - top[i]
                                       - total[i])
    for j in range(m):  # a kept prior, exactly
        for i in range(nb):
            t = np.uint64(t0 + i)
            lw = src[wr + j, t]
            dst[wr + j, t] = lw if keep[i] != 0.0 else dst[wr + j, t]
    for r in range(4):  # x = sum_j w_j x+_j
        for i in range(nb):
            xs[r, i] = 0.0
        for j in range(m):
            for i in range(nb):
                t = np.uint64(t0 + i)
                xs[r, i] += w[j, i] * dst[4 * j + r, t]
        for i in range(nb):
            x_mix[np.uint64(t0 + i), r] = xs[r, i]
    for q in range(10):  # P = sum_j w_j [(x+_j - x)(x+_j - x)' + P+_j], upper triangle
        r, s = ROW_OF[q], COLUMN_OF[q]
        for i in range(nb):
            top[i] = 0.0  # the entry's sum, in the scratch
        for j in range(m):
            pr = 4 * m + 10 * j + q
            for i in range(nb):
                t = np.uint64(t0 + i)
                d_r = dst[4 * j + r, t] - xs[r, i]
                d_s = dst[4 * j + s, t] - xs[s, i]
                top[i] += w[j, i] * (d_r * d_s + dst[pr, t])
        for i in range(nb):
            t = np.uint64(t0 + i)
            P_mix[t, r, s] = top[i]
            P_mix[t, s, r] = top[i]


@njit(cache=True)
def _block(src, dst, x_mix, P_mix, tp, c, z, t0, nb):
    """Tracks ``t0 .. t0 + nb``: every model's filters, then weights and combination.

    Returns the number of rows of ``z`` that are neither finite nor all NaN. Compiled once and
    called by both :func:`soa_step` and :func:`soa_step_parallel` (a call per block of
    :data:`BLOCK` tracks costs nothing measurable), rather than inlined into each.
    """
    m = (c.shape[0] - HEADER) // MODEL_CONSTANTS
    bad = 0
    for i in range(nb):
        z0, z1 = z[t0 + i, 0], z[t0 + i, 1]
        bad += 1 if (((z0 != z0) != (z1 != z1)) | (abs(z0) == math.inf)
                     | (abs(z1) == math.inf)) else 0
    det, sn, cs, lateral = np.empty(nb), np.empty(nb), np.empty(nb), np.empty((3, nb))
    for j in range(m):
        _filters(src, dst, tp, c, z, j, m, t0, nb, det, sn, cs, lateral)
    _mix(src, dst, x_mix, P_mix, c, m, t0, nb, np.empty((4, nb)), np.empty((m, nb)), det,
         sn, cs)
    return bad


@njit(cache=True)
def soa_step(src, dst, x_mix, P_mix, tp, c, z):
    """One MMAE step of the ``n`` tracks of ``z`` (module docstring), serially.

    For few tracks: no thread launch.

    Args:
        src: The bank's buffer ``(ROWS, >= n)``; read only.
        dst: The next buffer, the same shape; every row written. Must not alias ``src``.
        x_mix, P_mix: The combined estimate ``(n, 4)``, ``(n, 4, 4)``, eqs (4)-(5), written.
        tp: Per-track parameters ``(M, 4, >= n)`` (:func:`track_parameters`).
        c: Constants (:func:`constants`).
        z: Measurements ``(n, 2)``; a row with a NaN means none.

    Returns:
        The number of rows of ``z`` that are neither finite nor all NaN (then ``dst`` is
        meaningless).
    """
    n = z.shape[0]
    bad = 0
    for t0 in range(0, n, BLOCK):
        bad += _block(src, dst, x_mix, P_mix, tp, c, z, t0, min(BLOCK, n - t0))
    return bad


@njit(cache=True, parallel=True)
def soa_step_parallel(src, dst, x_mix, P_mix, tp, c, z):
    """:func:`soa_step` with its blocks split over numba's threads (the same numbers).

    Blocks are independent (no sum of floats runs across them), so the numbers are the
    serial kernel's bit for bit.
    """
    n = z.shape[0]
    blocks = (n + BLOCK - 1) // BLOCK
    bad = 0
    for b in prange(blocks):
        t0 = b * BLOCK
        bad += _block(src, dst, x_mix, P_mix, tp, c, z, t0, min(BLOCK, n - t0))
    return bad
