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
of their own, in the layout a tracker reads. The buffer has a few more columns than tracks
(:func:`columns`), so that its rows do not fall in the same cache sets. A step is, per block of
:data:`BLOCK` tracks (the block's segments of the rows stay in the L2 cache), one loop over the
block's tracks for each model (its mode is the same for every track, so the loop has no branch
on it), then loops over the block for the weights and the combination. The transcendentals
have loops of their own: a sinusoid's ``sin`` and ``cos`` once each per model
(``theta = (pi / L) u`` serves the transition and the Jacobian; the unfused kernels take
three), one ``log det E`` per filter, one ``exp`` per weight and one ``log`` per track. The
window of a lane change and a missing measurement are selects, and the indices over tracks are
unsigned, which spares numba's test for a negative index on every access.

**Vectorised.** LLVM's loop vectoriser turns these loops into 4-wide AVX2 code (``vmulpd`` on
``ymm`` registers) and runs it, which took four changes, each measured on this project's
machine (``docs/performance.md``):

- the block's kernels are compiled with their array arguments ``noalias``
  (:class:`NoAliasCompiler`; the callers pass arrays that do not overlap), so LLVM need not
  prove at run time that the stores into ``dst`` do not overwrite the loads from ``src``;
- each model's filters are a function of their own (:func:`_model_block`), not a loop over
  the models: LLVM 19 hoists a vectorised loop's run-time alias checks out of the enclosing
  loop, where they span every model's rows and always find a conflict, so the vectorised loop
  had never run (callgrind counted every track through the scalar remainder);
- ``z`` and the combined ``x`` and ``P`` are passed flat, and the block's scratch rows are
  flat at a stride known when compiling: with a run-time row length, LLVM vectorised the
  loops on the guess that ``z`` had one column, and fell back to scalar code each time;
- ``sin`` and ``cos`` are Taylor series about pi / 2 (:func:`_series_sin`; a lane change's
  phase is in [0, pi]), since a loop of ``math.sin`` calls is not vectorised: numba uses
  Intel's SVML only with an SVML-patched LLVM, which llvmlite's wheels are not (``numba -s``:
  "SVML Operational: False"). ``log`` and ``exp`` are polynomials on the floats' bits
  (:mod:`.vector_exp_log`, within 1-3 ulp of libm), libm giving a ``log`` argument outside
  the positive normal floats its value (:func:`_log_of`); ``sin`` and ``cos`` take libm only
  for a track inside its lane change's window whose phase is outside the series' range.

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
from numba.core.compiler import Compiler

from behavior_id.core.filters import (
    threading_layer,  # noqa: F401 - sets numba's threading layer
    vector_exp_log,
)
from behavior_id.core.filters.kalman import LOG_2PI, joseph_update, transported_covariance
from behavior_id.core.models.motion_model import (
    CARRY,
    LANE_TARGET,
    SINUSOID,
    SINUSOID_PRINTED_UNSHIFTED,
)


class NoAliasCompiler(Compiler):
    """numba's nopython pipeline with every array argument marked ``noalias`` for LLVM.

    numba applies this flag itself to a ``prange`` body that makes and views no array. For a
    function whose callers never pass overlapping arrays it is true, and it is what LLVM's
    loop vectoriser needs to prove that a loop's stores do not overwrite its loads.
    """

    def define_pipelines(self):
        """Numba's own pipelines, after setting the ``noalias`` flag they compile with."""
        self.state.flags.noalias = True
        return super().define_pipelines()


#: Tracks per block: a block's segments of the buffer's rows stay in the L2 cache.
BLOCK = 512
#: Length of a row of the block's scratch: ``BLOCK`` and a cache line. Rows 4 KiB apart fall
#: in the same sets of the L1 cache (a row of 512 doubles is 4 KiB), and a loop reading
#: several of them evicts its own data: that cost a fifth of the step's time.
SCRATCH_ROW = BLOCK + 8
#: Exponent below which a weight's ``exp`` is taken as 0: ``exp(-700)`` ~ 1e-304 is the last
#: normal double on the way down; below it ``exp`` takes glibc's slow underflow path and the
#: combination multiplies subnormals, each about a hundred times slower. The log-weights
#: are computed without it, so they are unchanged; the combined ``x`` and ``P`` move by less
#: than 1e-300 of a state.
UNDERFLOW = -700.0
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


def columns(n: int) -> int:
    """Columns of the buffer of ``n`` tracks: ``n``, padded so its rows do not share cache sets.

    A row of ``c`` doubles is ``8 c`` bytes; rows whose distance is a multiple of 4 KiB (a
    bank of 512, 1 024, ... tracks) fall in the same few sets of the L1 cache, and the loops,
    which read up to ~20 rows at once, evict their own data (a bank of 1 024 tracks stepped a
    quarter slower than one of 1 000). With ``c / 8`` odd, consecutive rows start in
    different sets and cycle through all of them. The kernels read only the first ``n``.
    """
    return n if n < 64 else (n + 15) // 16 * 16 + 8


#: Rows of a block's scratch besides its ``M`` rows of weights: ``det E``, two of sin and cos,
#: three of the lateral row of F, four of the sums of ``x`` and ten of ``P``.
SCRATCH_ROWS = 20


def new_scratch(m: int, n: int) -> np.ndarray:
    """Scratch for the blocks of ``n`` tracks of ``m`` models, one slab per block.

    Made once per bank and kept: allocated per block and step, the ~90 KiB of each block
    came and went from the heap, and glibc's trimming turned them into page faults, a third
    of a step's time at 10 000 tracks in some runs.
    """
    return np.empty(scratch_shape(m, n))


def scratch_shape(m: int, n: int) -> tuple[int, int, int]:
    """Shape of :func:`new_scratch`: blocks, rows, row length."""
    return (max(1, -(-n // BLOCK)), SCRATCH_ROWS + m, SCRATCH_ROW)


def new_buffer(m: int, n: int) -> np.ndarray:
    """An uninitialised buffer for ``n`` tracks of ``m`` models, ``(rows(m), columns(n))``."""
    return np.empty((rows(m), columns(n)))


def to_buffer(x: np.ndarray, P: np.ndarray, log_w: np.ndarray, log_lik: np.ndarray,
              nis: np.ndarray) -> np.ndarray:
    """The buffer of a bank given in the array-of-structures layout ``(n, M, ...)``.

    ``P``'s upper triangle is kept (the kernels read only that); the padding columns
    (:func:`columns`) are zero.
    """
    n, m = log_w.shape
    buf = np.zeros((rows(m), columns(n)))
    lay = layout(m)
    buf[lay["x"], :n] = x.reshape(n, 4 * m).T
    buf[lay["P"], :n] = P[:, :, _IU[0], _IU[1]].reshape(n, 10 * m).T
    buf[lay["log_w"], :n] = log_w.T
    buf[lay["log_lik"], :n] = log_lik.T
    buf[lay["nis"], :n] = nis.T
    return buf


def model_x(buf: np.ndarray, m: int, n: int) -> np.ndarray:
    """Per-model means ``(n, M, 4)``: a strided view of the buffer."""
    return buf[layout(m)["x"], :n].reshape(m, 4, n).transpose(2, 0, 1)


def model_P(buf: np.ndarray, m: int, n: int) -> np.ndarray:
    """Per-model covariances ``(n, M, 4, 4)``, made whole from their upper triangles (a copy)."""
    upper = buf[layout(m)["P"], :n].reshape(m, 10, n)
    return np.ascontiguousarray(upper[:, UPPER].transpose(3, 0, 1, 2))


def track_rows(buf: np.ndarray, name: str, m: int, n: int) -> np.ndarray:
    """``log_w``, ``log_lik`` or ``nis`` ``(n, M)``: a strided view of the buffer."""
    return buf[layout(m)[name], :n].T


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


#: Half-width of the range of :func:`_series_sin` and :func:`_series_cos` about pi / 2. A
#: sinusoid's phase is in [0, pi] inside its window, and the printed entries' phase at ``x``
#: lies below it by ``(pi / L) vx T`` (about 0.06 here): 2.2 covers both with room.
SERIES_RANGE = 2.2
HALF_PI = 0.5 * math.pi
#: Taylor coefficients of sin y (y^1 .. y^25) and cos y (y^0 .. y^26), y = theta - pi / 2.
#: Their truncation error at |y| = 2.2 is below 2e-19; the sum's rounding leaves ~1e-15
#: (``tests/test_bank_kernels.py`` checks both against libm on the whole range).
_SIN_TERMS = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(13))
_COS_TERMS = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(14))


@njit(inline="always")
def _sin_y(y):
    """The sine of ``y`` by its Taylor series, for |y| <= :data:`SERIES_RANGE`."""
    return y * vector_exp_log.horner(_SIN_TERMS, y * y)


@njit(inline="always")
def _cos_y(y):
    """The cosine of ``y`` by its Taylor series, for |y| <= :data:`SERIES_RANGE`."""
    return vector_exp_log.horner(_COS_TERMS, y * y)


@njit(inline="always")
def _series_sin(theta):
    """The sine of ``theta`` as cos(theta - pi / 2), the argument clamped into the series' range.

    A loop of ``math.sin`` calls is not vectorised (numba's LLVM has no vector libm); this
    is a polynomial, and it is. Outside the range its value is wrong; the caller recomputes
    those with libm.
    """
    y = min(max(theta - HALF_PI, -SERIES_RANGE), SERIES_RANGE)
    return _cos_y(y)


@njit(inline="always")
def _series_cos(theta):
    """The cosine of ``theta`` as -sin(theta - pi / 2), as :func:`_series_sin`."""
    y = min(max(theta - HALF_PI, -SERIES_RANGE), SERIES_RANGE)
    return -_sin_y(y)


@njit(cache=True)
def series_sin_cos(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_series_sin` and :func:`_series_cos` of each entry of ``theta`` (for the tests)."""
    s, c = np.empty_like(theta), np.empty_like(theta)
    for i in range(theta.shape[0]):
        s[i], c[i] = _series_sin(theta[i]), _series_cos(theta[i])
    return s, c


@njit(inline="always")
def _log_of(a, out, nb):
    """``out[:nb] = log a[:nb]``, vectorised, and libm for an entry outside its domain.

    :mod:`.vector_exp_log` for every entry (a vectorised loop), then libm for each one that is
    not a positive normal float (zero, negative, subnormal, infinite, NaN), whose value it
    gives; so a track's numbers do not depend on the other tracks of its block.
    """
    for i in range(nb):
        out[i] = vector_exp_log.log(a[i])
    for i in range(nb):
        if not vector_exp_log.log_domain(a[i]):
            out[i] = math.log(a[i])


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
    z0, z1 = z[2 * t], z[2 * t + 1]  # z flat: a stride LLVM knows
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

    Loops of their own: the arguments of a sinusoid's ``sin`` and ``cos``, their series
    (:func:`_series_sin`; libm for an argument outside the series' range), and the lateral
    row of F and ``vy-`` per track (``lateral`` ``(3, nb)``: its entries in columns ``x`` and
    ``vx``, and ``vy-``; a linear model's entries in columns ``y`` and ``vy`` are the same for
    every track). Then one loop of filters: :func:`_predict_update` is inlined once, into
    :func:`_model_block`, which keeps numba's compile time down.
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
        for i in range(nb):  # sin and cos once per model and track, by series (vectorised)
            lateral[0, i], lateral[1, i] = sn[i], cs[i]  # the arguments, for the fix-up
            sn[i] = _series_sin(sn[i])
            cs[i] = _series_cos(cs[i])
        # libm where an argument is outside the series' range, for a track inside its window
        # only: outside it the values are not used, and a track past its window (most of
        # them, in a long replay) would cost two libm calls per model and step
        for i in range(nb):
            t = np.uint64(t0 + i)  # unsigned: no wraparound test on the index
            u = src[xr, t] + src[xr + 1, t] * dt - tp[j, 1, t]  # as in the next loop
            if (u >= 0.0) & (u <= length):
                if abs(lateral[0, i] - HALF_PI) > SERIES_RANGE:
                    sn[i] = math.sin(lateral[0, i])
                if abs(lateral[1, i] - HALF_PI) > SERIES_RANGE:
                    cs[i] = math.cos(lateral[1, i])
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
    _log_of(det, sn, nb)  # into sn, free again (the sines were used above)
    for i in range(nb):  # log L = -(e' E^-1 e + log det E + 2 log 2 pi) / 2
        t = np.uint64(t0 + i)
        dst[lr, t] = -0.5 * (dst[nr, t] + sn[i] + 2.0 * LOG_2PI)


@njit(inline="always")
def _mix(src, dst, x_mix, P_mix, c, m, t0, nb, xs, pu, w, top, keep, total):
    """Weights, eqs (1)-(3), and combination, eqs (4)-(5), of tracks ``t0 .. t0 + nb``.

    Writes the combined ``x`` and ``P`` into ``x_mix`` and ``P_mix``, those of ``(n, 4)`` and
    ``(n, 4, 4)`` arrays made flat. Scratch: ``xs`` and ``pu`` flat, 4 and 10 rows of
    :data:`SCRATCH_ROW` (the sums of ``x`` and of ``P``'s upper triangle), ``w`` ``(M, nb)``,
    and ``top``, ``keep``, ``total`` ``(nb,)``.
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
    for j in range(m):  # v_j = exp(u_j - top): one exp per weight, vectorised
        for i in range(nb):
            w[j, i] = vector_exp_log.exp(w[j, i]) if w[j, i] > UNDERFLOW else 0.0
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
            _log_of(w[j], xs, nb)  # into xs, filled afresh below
            for i in range(nb):
                t = np.uint64(t0 + i)
                dst[wr + j, t] = xs[i]
    else:  # log w+_j = u_j - top - log sum v
        _log_of(total, xs, nb)  # into xs, filled afresh below
        for j in range(m):
            for i in range(nb):
                t = np.uint64(t0 + i)
                dst[wr + j, t] = (src[wr + j, t] + dst[lr + j, t] - top[i]
                                       - xs[i])
    for j in range(m):  # a kept prior, exactly
        for i in range(nb):
            t = np.uint64(t0 + i)
            lw = src[wr + j, t]
            dst[wr + j, t] = lw if keep[i] != 0.0 else dst[wr + j, t]
    B = SCRATCH_ROW  # xs and pu are flat, a row every B: offsets LLVM knows at compile time
    for i in range(nb):  # x = sum_j w_j x+_j
        xs[i] = 0.0
        xs[B + i] = 0.0
        xs[2 * B + i] = 0.0
        xs[3 * B + i] = 0.0
    for j in range(m):
        xr = 4 * j
        for i in range(nb):
            t = np.uint64(t0 + i)
            wj = w[j, i]
            xs[i] += wj * dst[xr, t]
            xs[B + i] += wj * dst[xr + 1, t]
            xs[2 * B + i] += wj * dst[xr + 2, t]
            xs[3 * B + i] += wj * dst[xr + 3, t]
    for i in range(nb):
        for q in range(10):
            pu[q * B + i] = 0.0
    for j in range(m):  # P = sum_j w_j [(x+_j - x)(x+_j - x)' + P+_j], upper triangle
        xr, pr = 4 * j, 4 * m + 10 * j
        for i in range(nb):
            t = np.uint64(t0 + i)
            wj = w[j, i]
            d0, d1 = dst[xr, t] - xs[i], dst[xr + 1, t] - xs[B + i]
            d2, d3 = dst[xr + 2, t] - xs[2 * B + i], dst[xr + 3, t] - xs[3 * B + i]
            pu[i] += wj * (d0 * d0 + dst[pr, t])
            pu[B + i] += wj * (d0 * d1 + dst[pr + 1, t])
            pu[2 * B + i] += wj * (d0 * d2 + dst[pr + 2, t])
            pu[3 * B + i] += wj * (d0 * d3 + dst[pr + 3, t])
            pu[4 * B + i] += wj * (d1 * d1 + dst[pr + 4, t])
            pu[5 * B + i] += wj * (d1 * d2 + dst[pr + 5, t])
            pu[6 * B + i] += wj * (d1 * d3 + dst[pr + 6, t])
            pu[7 * B + i] += wj * (d2 * d2 + dst[pr + 7, t])
            pu[8 * B + i] += wj * (d2 * d3 + dst[pr + 8, t])
            pu[9 * B + i] += wj * (d3 * d3 + dst[pr + 9, t])
    for i in range(nb):  # into the tracker's layout, x (n, 4) and P (n, 4, 4), flat here
        t = np.uint64(t0 + i)
        b = 4 * t
        x_mix[b], x_mix[b + 1] = xs[i], xs[B + i]
        x_mix[b + 2], x_mix[b + 3] = xs[2 * B + i], xs[3 * B + i]
        p0, p1, p2, p3, p4 = pu[i], pu[B + i], pu[2 * B + i], pu[3 * B + i], pu[4 * B + i]
        p5, p6, p7, p8, p9 = (pu[5 * B + i], pu[6 * B + i], pu[7 * B + i], pu[8 * B + i],
                              pu[9 * B + i])
        b = 16 * t
        P_mix[b], P_mix[b + 1], P_mix[b + 2], P_mix[b + 3] = p0, p1, p2, p3
        P_mix[b + 4], P_mix[b + 5], P_mix[b + 6], P_mix[b + 7] = p1, p4, p5, p6
        P_mix[b + 8], P_mix[b + 9], P_mix[b + 10], P_mix[b + 11] = p2, p5, p7, p8
        P_mix[b + 12], P_mix[b + 13], P_mix[b + 14], P_mix[b + 15] = p3, p6, p8, p9


@njit(cache=True, error_model="numpy", pipeline_class=NoAliasCompiler)
def _model_block(src, dst, tp, c, z, j, m, t0, nb, det, sn, cs, lateral):
    """Model ``j`` of tracks ``t0 .. t0 + nb`` (:func:`_filters`), a function of its own.

    Not inlined into the loop over the models on purpose: LLVM (19 and later) hoists a
    vectorised loop's run-time alias checks out of an enclosing loop, where they span the
    rows of every model and always find a conflict, so the vectorised loop never ran (all
    of a block's tracks went through the scalar remainder: counted with callgrind).
    """
    _filters(src, dst, tp, c, z, j, m, t0, nb, det, sn, cs, lateral)


@njit(cache=True, error_model="numpy", pipeline_class=NoAliasCompiler)
def _block_kernel(src, dst, x_mix, P_mix, tp, c, z, t0, nb, det, sn, cs, lateral, xs, pu, w):
    """Tracks ``t0 .. t0 + nb``: every model's filters, then weights and combination.

    Compiled with its array arguments ``noalias`` (:class:`NoAliasCompiler`), which lets
    LLVM vectorise its loops over the block's tracks: the caller passes arrays that do not
    overlap. ``x_mix``, ``P_mix`` and ``z`` are flat (:func:`_mix`, :func:`_predict_update`);
    ``det``, ``sn``, ``cs`` ``(nb,)``, ``lateral`` ``(3, nb)``, ``xs``, ``pu`` (flat) and
    ``w`` ``(M, nb)`` are scratch.
    """
    m = (c.shape[0] - HEADER) // MODEL_CONSTANTS
    for j in range(m):
        _model_block(src, dst, tp, c, z, j, m, t0, nb, det, sn, cs, lateral)
    _mix(src, dst, x_mix, P_mix, c, m, t0, nb, xs, pu, w, det, sn, cs)


@njit(cache=True)
def _block(src, dst, x_mix, P_mix, tp, c, z, t0, nb, scratch):
    """Tracks ``t0 .. t0 + nb``: check ``z``'s rows, then :func:`_block_kernel` on ``scratch``.

    ``scratch`` is the block's ``(SCRATCH_ROWS + M, SCRATCH_ROW)`` (:func:`new_scratch`); its
    rows are handed to the kernel as separate arrays. Returns the number of rows of ``z`` that
    are neither finite nor all NaN. Compiled once and called by both :func:`soa_step` and
    :func:`soa_step_parallel` (a call per block of :data:`BLOCK` tracks costs nothing
    measurable), rather than inlined into each.
    """
    bad = 0
    for i in range(nb):
        z0, z1 = z[t0 + i, 0], z[t0 + i, 1]
        bad += 1 if (((z0 != z0) != (z1 != z1)) | (abs(z0) == math.inf)
                     | (abs(z1) == math.inf)) else 0
    _block_kernel(src, dst, x_mix.reshape(-1), P_mix.reshape(-1), tp, c, z.reshape(-1), t0, nb,
                  scratch[0], scratch[1],
                  scratch[2], scratch[3:6], scratch[6:10].reshape(-1), scratch[10:20].reshape(-1),
                  scratch[20:])
    return bad


@njit(cache=True)
def soa_step(src, dst, x_mix, P_mix, tp, c, z, scratch):
    """One MMAE step of the ``n`` tracks of ``z`` (module docstring), serially.

    For few tracks: no thread launch.

    Args:
        src: The bank's buffer ``(ROWS, >= n)``; read only.
        dst: The next buffer, the same shape; every row written. Must not alias ``src``.
        x_mix, P_mix: The combined estimate ``(n, 4)``, ``(n, 4, 4)``, eqs (4)-(5), written.
        tp: Per-track parameters ``(M, 4, >= n)`` (:func:`track_parameters`).
        c: Constants (:func:`constants`).
        z: Measurements ``(n, 2)``; a row with a NaN means none.
        scratch: The blocks' scratch (:func:`new_scratch`), written.

    Returns:
        The number of rows of ``z`` that are neither finite nor all NaN (then ``dst`` is
        meaningless).
    """
    n = z.shape[0]
    bad = 0
    for t0 in range(0, n, BLOCK):
        bad += _block(src, dst, x_mix, P_mix, tp, c, z, t0, min(BLOCK, n - t0),
                      scratch[t0 // BLOCK])
    return bad


@njit(cache=True, parallel=True)
def soa_step_parallel(src, dst, x_mix, P_mix, tp, c, z, scratch):
    """:func:`soa_step` with its blocks split over numba's threads (the same numbers).

    Blocks are independent (no sum of floats runs across them), so the numbers are the
    serial kernel's bit for bit.
    """
    n = z.shape[0]
    blocks = (n + BLOCK - 1) // BLOCK
    bad = 0
    for b in prange(blocks):
        t0 = b * BLOCK
        bad += _block(src, dst, x_mix, P_mix, tp, c, z, t0, min(BLOCK, n - t0), scratch[b])
    return bad
