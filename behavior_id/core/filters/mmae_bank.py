"""Classic Multiple Model Adaptive Estimation (MMAE) bank, batched over tracks and models.

For each of ``n`` independent tracks the bank runs ``M`` maneuver filters side by side (paper
section "Behavior identification model with multiple model filters"):

1. model-specific filtering: an EKF predict and update per model (:mod:`.kalman`);
2. model probability update, eqs (1)-(3), in log space (:func:`.mixture.update_log_weights`);
3. combination, eqs (4)-(5) (:func:`.mixture.combine`).

One :meth:`MMAEBank.step` serves every track and model with compiled loops over the flat
``n * M`` filter axis; there is no Python loop over tracks.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import get_num_threads

from behavior_id.core import argument_checks as check
from behavior_id.core.filters import soa_step as soa
from behavior_id.core.filters.fused_step import bank_step, bank_step_parallel
from behavior_id.core.filters.kalman import predict_kernel, update_kernel
from behavior_id.core.filters.mixture import combine_kernel, log_weights_kernel
from behavior_id.core.models.motion_model import N_PARAMS, MotionModel

#: The maneuvers a bank's weights are reported for, in order (models are named by them).
MANEUVERS = ("straight", "left", "right")

#: Tracks from which a step runs on all of numba's threads (``NUMBA_NUM_THREADS``, or
#: ``numba.set_num_threads``); below it, starting the threads costs more than they save.
PARALLEL_TRACKS = 1000


@dataclass(frozen=True)
class BankState:
    """Per-model filter state of a bank.

    Attributes:
        x: Per-model means ``(n, M, 4)``.
        P: Per-model covariances ``(n, M, 4, 4)``.
        log_w: Normalised model log-weights ``(n, M)``.
    """

    x: np.ndarray
    P: np.ndarray
    log_w: np.ndarray


def _readonly(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.setflags(write=False)  # a third faster than ``view.flags.writeable = False``
    return view


def _references(array: np.ndarray) -> int:
    """CPython's count of references to ``array``, called with a local name of the caller."""
    return sys.getrefcount(array)


def _unshared_references() -> int:
    """What :func:`_references` gives for an array that only one local name refers to.

    Measured, not assumed, since how CPython counts a call's arguments differs by version.
    """
    array = np.empty(1)
    return _references(array)


#: :func:`_references` of an array only its caller's local name refers to.
UNSHARED_REFERENCES = _unshared_references()


def _reused(array: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    """``array`` to be written over if only the caller's local refers to it; else a new one.

    Reused only with ``shape``, and counted as :func:`_references` counts (one call deep).

    A view (``bank.x``, ``bank.model_x``, a DataFrame on one) holds a reference to the array
    it views, so an array a user kept is never reused.
    """
    if (array is not None and array.shape == shape
            and sys.getrefcount(array) == UNSHARED_REFERENCES):
        return array
    return np.empty(shape)


def _reused_viewed(array: np.ndarray | None, view: np.ndarray | None,
                   shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``array`` and its read-only ``view``, to be written over if nothing else refers to them.

    As :func:`_reused`, for an array the bank hands out through one read-only view of its
    own (``bank.x``, ``bank.P`` after a soa step), made once per array rather than once per
    read: the view's reference to its base is the one expected beyond the caller's local. A
    user who kept the view, or made another view or a DataFrame of the array, adds one.
    """
    if (view is not None and view.base is array and array.shape == shape
            and sys.getrefcount(view) == UNSHARED_REFERENCES
            and sys.getrefcount(array) == UNSHARED_REFERENCES + 1):
        return array, view
    array = np.empty(shape)
    return array, _readonly(array)


def _reject_bad_rows(z: np.ndarray) -> None:
    """Raise on the first row of ``z`` that is neither finite nor all NaN, if there is one."""
    missing = np.isnan(z)
    partial = missing.any(axis=1) & ~missing.all(axis=1)
    if partial.any() or np.isinf(z).any():
        bad = int(np.flatnonzero(partial | np.isinf(z).any(axis=1))[0])
        raise ValueError(f"z row {bad} must be finite or all NaN (no measurement); "
                         f"got {check.show(z[bad])}")


#: The kernels a bank steps with:
#:
#: * ``"unfused"``: four kernels over the whole bank (predict, update, weights, combine), the
#:   reference the others are tested against;
#: * ``"fused"``: one compiled pass per track (:mod:`.fused_step`), the same weights bit for
#:   bit, the combined ``x`` and ``P`` within the last bit;
#: * ``"soa"``: the structure-of-arrays step (:mod:`.soa_step`), within a relative 1e-10.
KERNELS = ("unfused", "fused", "soa")
#: The kernel a new bank starts with (its ``kernel`` attribute switches it). ``"unfused"`` for
#: now: the faster kernels move the combined estimate in its last bits, and the traffic runs'
#: ``risk_events.csv`` writes some float columns at full precision, so the committed
#: highway-env tables would no longer rerun byte for byte (the soa kernel moves the weights
#: in their last bits too).
KERNEL = "unfused"
#: Tracks from which the soa kernel splits its blocks over numba's threads (:func:`.soa_step.
#: soa_step_parallel`); below it, or with one thread (``NUMBA_NUM_THREADS=1``,
#: ``numba.set_num_threads(1)``), the serial kernel, which launches no threads: the threaded
#: kernel on one thread trails it by a few percent. Measured by ``behavior-id benchmark``
#: (``soa_crossover.csv``) on numba's TBB layer: two threads ran 0.86-0.94 times the serial
#: kernel at 512 tracks (one block, four runs), 1.10-1.59 times at 1 024 (five runs; the
#: machine's second core gives from little to a whole core). (On the workqueue layer, whose
#: launch costs more, the crossover had been 2 048.)
SOA_PARALLEL_TRACKS = 1024

class MMAEBank:
    """A bank of maneuver filters for ``n`` tracks (paper eqs 1-5).

    Args:
        models: The ``M`` motion models, e.g. ``[ConstantVelocity(), SinusoidalLaneChange(...)]``;
            weights are reported in this order.
        dt: Sampling time T [s].
        Q: Process noise covariance, ``(4, 4)`` for all models or ``(M, 4, 4)`` one per model.
        R: Measurement noise covariance ``(2, 2)`` of the measured position [m^2].
        x0: Initial state ``(4,)`` for every track or ``(n, 4)``, as ``(x, vx, y, vy)``.
        P0: Initial covariance ``(4, 4)`` or ``(n, 4, 4)``.
        weight_floor: Lower bound on every weight, ``0 <= floor < 1/M`` (0: classic MMAE).
        n_tracks: Number of tracks (0 or more) when ``x0`` and ``P0`` are given for one track.

    Attributes:
        kernel: The kernels :meth:`step` runs, one of :data:`KERNELS`; starts as
            :data:`KERNEL`. Threads from :data:`PARALLEL_TRACKS` tracks (``"fused"``) or
            :data:`SOA_PARALLEL_TRACKS` (``"soa"``) on.

    Raises:
        ValueError: On a wrong shape, a non-finite value, a non-symmetric or non-PSD covariance
            (R must be positive definite), or a floor outside its range.
    """

    def __init__(
        self,
        models: Sequence[MotionModel],
        dt: float,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        *,
        weight_floor: float = 0.0,
        n_tracks: int | None = None,
    ) -> None:
        models = tuple(models)
        if not models or not all(isinstance(m, MotionModel) for m in models):
            raise ValueError(f"models must be a non-empty sequence of MotionModel; got {models!r}")
        m = len(models)
        self.models = models
        self.dt = check.positive_scalar("dt", dt)
        self.weight_floor = check.real_number("weight_floor", weight_floor)
        if not 0.0 <= self.weight_floor < 1.0 / m:
            raise ValueError(f"weight_floor must be in [0, 1/M) = [0, {1.0 / m:.4g}); "
                             f"got {weight_floor!r}")

        Q = check.covariance("Q", check.float_array("Q", Q, [(4, 4), (m, 4, 4)]))
        R = check.covariance("R", check.float_array("R", R, [(2, 2)]), definite=True)
        x0 = check.finite("x0", check.float_array("x0", x0, [(4,), (-1, 4)]))
        P0 = check.covariance("P0", check.float_array("P0", P0, [(4, 4), (-1, 4, 4)]))
        if n_tracks is not None and (isinstance(n_tracks, bool)
                                     or not isinstance(n_tracks, int | np.integer)
                                     or n_tracks < 0):
            raise ValueError(f"n_tracks must be a non-negative integer; got {n_tracks!r}")
        sizes = {s for s in (x0.shape[0] if x0.ndim == 2 else None,
                             P0.shape[0] if P0.ndim == 3 else None, n_tracks) if s is not None}
        if len(sizes) > 1:
            raise ValueError(f"x0, P0 and n_tracks disagree on the number of tracks: "
                             f"x0 {x0.shape}, P0 {P0.shape}, n_tracks={n_tracks!r}")
        n = int(sizes.pop()) if sizes else 1

        self.R = R
        self.Q = np.broadcast_to(Q, (m, 4, 4)).copy()
        self._base_params = np.stack([model.params for model in models])
        self._params = np.ascontiguousarray(np.broadcast_to(self._base_params, (n, m, N_PARAMS)))
        self.state = BankState(
            x=np.ascontiguousarray(np.broadcast_to(x0[..., None, :] if x0.ndim == 2 else x0,
                                                   (n, m, 4))),
            P=np.ascontiguousarray(np.broadcast_to(P0[..., None, :, :] if P0.ndim == 3 else P0,
                                                   (n, m, 4, 4))),
            log_w=np.full((n, m), -np.log(m)),
        )
        self._log_lik, self._nis = np.empty((0, m)), np.empty((0, m))
        self.kernel = KERNEL
        self._refresh_buffers(np.zeros(n, dtype=bool))

    # -- storage: the array-of-structures fields, or the soa kernel's buffer ------------------
    #
    # After a step with the soa kernel the bank lives in its buffer (:mod:`.soa_step`), and
    # the readers below take views of it. Anything that changes the bank otherwise (tracks
    # added or dropped, weights set, IMM's mixing) first writes the buffer back into the
    # fields (:meth:`_flush`); the next soa step builds a buffer from them again.

    _buf: np.ndarray | None = None
    #: The buffer, combined x and combined P of the step before the last soa step: the next
    #: soa step's outputs if nothing outside the bank refers to them (:func:`_reused`).
    _spare: tuple[np.ndarray, ...] | None = None
    #: Read-only views of the combined x and P of the last soa step (:func:`_reused_viewed`).
    _x_view: np.ndarray | None = None
    _P_view: np.ndarray | None = None
    #: The soa kernel's scratch (:func:`.soa_step.new_scratch`), kept between steps.
    _scratch: np.ndarray | None = None
    _scratch_of: tuple[int, int] | None = None
    _tp_of: np.ndarray | None = None
    _constants_of: tuple | None = None

    @property
    def state(self) -> BankState:
        """Per-model filter state (a copy of the covariances after a soa step)."""
        self._flush()
        return self._state

    @state.setter
    def state(self, value: BankState) -> None:
        self._flush()
        self._state = value

    def _flush(self) -> None:
        """Write the soa kernel's buffer back into the fields, and drop it."""
        buf = self._buf
        if buf is None:
            return
        m, n = len(self.models), self._x_mix.shape[0]
        self._buf = self._spare = self._x_view = self._P_view = None
        self._state = BankState(x=np.ascontiguousarray(soa.model_x(buf, m, n)),
                                P=soa.model_P(buf, m, n),
                                log_w=np.ascontiguousarray(soa.track_rows(buf, "log_w", m, n)))
        self._log_lik = np.ascontiguousarray(soa.track_rows(buf, "log_lik", m, n))
        self._nis = np.ascontiguousarray(soa.track_rows(buf, "nis", m, n))

    def _soa_view(self, name: str) -> np.ndarray:
        """A read-only view of the buffer (``model_P``: a read-only copy), made once per step.

        The combined ``x`` and ``P`` are not in the buffer: the kernel writes them into arrays
        of their own, read as the unfused step's are.
        """
        views = self._views
        view = views.get(name)
        if view is None:
            buf, m, n = self._buf, len(self.models), self._x_mix.shape[0]
            if name == "model_P":
                view = soa.model_P(buf, m, n)
            else:
                view = (soa.model_x(buf, m, n) if name == "model_x" else
                        soa.track_rows(buf, name, m, n))
            views[name] = view = _readonly(view)
        return view

    # -- stepping -------------------------------------------------------------------------------

    def step(self, z: np.ndarray) -> None:
        """Advance every track by one predict and one update.

        Args:
            z: Measured positions ``(n, 2)`` as ``(x [m], y [m])`` in the road frame. A row of
                NaN means no measurement for that track: predict only, weights unchanged.

        Raises:
            ValueError: If ``z`` has the wrong shape, contains an infinite value, or a row is
                only partly NaN.
        """
        n = self.n_tracks
        if not (type(z) is np.ndarray and z.dtype == np.float64 and z.shape == (n, 2)):
            z = check.float_array("z", z, [(n, 2)])
        if n == 0:
            return
        kernel = self.kernel
        if kernel == "soa":
            self._step_soa(z)  # checks z's rows in its pass
            return
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}; got {kernel!r}")
        self._flush()
        if kernel == "fused":
            self._step_fused(z)  # checks z's rows in its pass
            return
        if not np.isfinite(z).all():  # the detailed check only when something is off
            _reject_bad_rows(z)
        self._step_unfused(z)

    def _step_soa(self, z: np.ndarray) -> None:
        """The step on the structure-of-arrays buffer (:mod:`.soa_step`).

        The kernel writes a whole new buffer and combined ``x`` and ``P``: those of the step
        before last when nothing outside the bank refers to them any more, new arrays
        otherwise, so an array read from the bank before a step keeps its values.
        """
        src = self._buf
        if src is None:  # from the fields: the first soa step, or after a change
            s = self._state
            src = soa.to_buffer(s.x, s.P, s.log_w, self._log_lik, self._nis)
        if self._tp_of is not self._params:  # parameters re-anchored or tracks changed
            self._tp, self._tp_of = soa.track_parameters(self._params), self._params
        of = self._constants_of  # the step's constants, made again if one was replaced
        if (of is None or of[0] is not self.Q or of[1] is not self.R or of[2] != self.dt
                or of[3] != self.weight_floor):
            self._constants = soa.constants(self._base_params, self.Q, self.R, self.dt,
                                            self.weight_floor)
            self._constants_of = (self.Q, self.R, self.dt, self.weight_floor)
        n = self.n_tracks
        # one compiled specialisation: a strided z (a column of a longer array) made
        # contiguous, not compiled for (a kernel of this size compiles for tens of seconds)
        z = z if z.flags.c_contiguous else np.ascontiguousarray(z)
        # double buffering: the outputs of the step before last are written over when nothing
        # outside the bank still refers to them (a fresh array costs its page faults, ~0.3 ms
        # per 4 MB); an array a user kept, or a view of it, keeps its values
        spare, self._spare = self._spare, None
        old_buf, old_x, old_P, old_x_view, old_P_view = spare if spare else (None,) * 5
        del spare  # the locals are now the only references the bank holds
        dst = _reused(old_buf, src.shape)
        x_mix, x_view = _reused_viewed(old_x, old_x_view, (n, 4))
        P_mix, P_view = _reused_viewed(old_P, old_P_view, (n, 4, 4))
        del old_x_view, old_P_view
        scratch, key = self._scratch, (len(self.models), n)
        if scratch is None or self._scratch_of != key:  # made once per bank size
            scratch, self._scratch_of = soa.new_scratch(*key), key
            self._scratch = scratch
        kernel = (soa.soa_step_parallel if n >= SOA_PARALLEL_TRACKS and get_num_threads() > 1
                  else soa.soa_step)
        if kernel(src, dst, x_mix, P_mix, self._tp, self._constants, z, scratch):
            _reject_bad_rows(z)  # before anything is kept
        self._spare = (src, self._x_mix, self._P_mix, self._x_view, self._P_view)
        self._buf = dst
        self._x_mix, self._P_mix = x_mix, P_mix
        self._x_view, self._P_view = x_view, P_view
        self._views: dict[str, np.ndarray] = {}

    def _step_fused(self, z: np.ndarray) -> None:
        """The step as one compiled pass over the tracks (:mod:`.fused_step`).

        Every step writes fresh arrays, as the unfused step does, so an array read from the
        bank (``x``, ``model_P``, ...) before a step keeps its values after it.
        """
        n, m = self.n_tracks, self.n_models
        s = self.state
        new = BankState(x=np.empty(s.x.shape), P=np.empty(s.P.shape), log_w=np.empty((n, m)))
        log_lik, nis = np.empty((n, m)), np.empty((n, m))
        x_mix, P_mix = np.empty((n, 4)), np.empty((n, 4, 4))
        kernel = bank_step_parallel if n >= PARALLEL_TRACKS else bank_step
        if kernel(s.x, s.P, s.log_w, self._params, self.Q, self.R, z, self.dt,
                  self.weight_floor, new.x, new.P, new.log_w, log_lik, nis, x_mix, P_mix,
                  np.empty((n, m))):
            _reject_bad_rows(z)  # before anything is kept
        self.state = new
        self._log_lik, self._nis = log_lik, nis
        self._x_mix, self._P_mix = x_mix, P_mix

    def _step_unfused(self, z: np.ndarray) -> None:
        """The step as four kernels over the whole bank: predict, update, weights, combine.

        Kept as the reference the fused pass is tested and benchmarked against.
        """
        n, m = self.n_tracks, self.n_models
        s = self.state
        x_prior, P_prior = self._prior  # internal scratch, never exposed
        predict_kernel(s.x.reshape(-1, 4), s.P.reshape(-1, 4, 4),
                       self._params.reshape(-1, N_PARAMS), self.Q, self.dt, x_prior, P_prior)
        # C-contiguous outputs: the kernels write through reshape views, which must not copy
        new = BankState(x=np.empty(s.x.shape), P=np.empty(s.P.shape), log_w=np.empty((n, m)))
        log_lik, nis = np.empty((n, m)), np.empty((n, m))
        update_kernel(x_prior, P_prior, z, self.R[None], new.x.reshape(-1, 4),
                      new.P.reshape(-1, 4, 4), log_lik.reshape(-1), nis.reshape(-1))
        log_weights_kernel(s.log_w, log_lik, self.weight_floor, new.log_w)
        x_mix, P_mix = np.empty((n, 4)), np.empty((n, 4, 4))
        combine_kernel(np.exp(new.log_w), new.x.reshape(-1, 4), new.P.reshape(-1, 4, 4),
                       x_mix, P_mix)
        self.state = new
        self._log_lik, self._nis = log_lik, nis
        self._x_mix, self._P_mix = x_mix, P_mix

    # -- tracks and anchors ---------------------------------------------------------------------

    def add_tracks(self, x0: np.ndarray, P0: np.ndarray) -> None:
        """Append tracks with uniform weights and the models' own parameters.

        Args:
            x0: Initial states ``(k, 4)``.
            P0: Initial covariance ``(4, 4)`` for all, or ``(k, 4, 4)``.

        Raises:
            ValueError: On a wrong shape, a non-finite state or an invalid covariance.
        """
        self._flush()
        x0 = check.finite("x0", check.float_array("x0", x0, [(-1, 4)]))
        k, m = x0.shape[0], self.n_models
        P0 = check.covariance("P0", check.float_array("P0", P0, [(4, 4), (k, 4, 4)]))
        s = self.state
        self.state = BankState(
            x=np.ascontiguousarray(np.concatenate(
                [s.x, np.broadcast_to(x0[:, None, :], (k, m, 4))])),
            P=np.ascontiguousarray(np.concatenate(
                [s.P, np.broadcast_to(P0 if P0.ndim == 2 else P0[:, None], (k, m, 4, 4))])),
            log_w=np.ascontiguousarray(np.concatenate([s.log_w, np.full((k, m), -np.log(m))])))
        self._params = np.ascontiguousarray(np.concatenate(
            [self._params, np.broadcast_to(self._base_params, (k, m, N_PARAMS))]))
        self._refresh_buffers(np.concatenate([np.ones(self.n_tracks - k, bool),
                                                 np.zeros(k, bool)]))

    def keep_tracks(self, keep: np.ndarray) -> None:
        """Keep only the tracks where ``keep`` is true (in their order).

        Args:
            keep: Boolean mask ``(n,)``.

        Raises:
            ValueError: If the mask has the wrong shape or type.
        """
        self._flush()
        keep = np.asarray(keep)
        if keep.shape != (self.n_tracks,) or keep.dtype != bool:
            raise ValueError(f"keep must be a boolean mask of shape ({self.n_tracks},); "
                             f"got {keep.dtype} {keep.shape}")
        s = self.state
        self.state = BankState(x=np.ascontiguousarray(s.x[keep]),
                               P=np.ascontiguousarray(s.P[keep]),
                               log_w=np.ascontiguousarray(s.log_w[keep]))
        self._params = np.ascontiguousarray(self._params[keep])
        self._log_lik, self._nis = self._log_lik[keep], self._nis[keep]
        self._x_mix, self._P_mix = self._x_mix[keep], self._P_mix[keep]
        self._prior = (np.empty((self.n_tracks * self.n_models, 4)),
                       np.empty((self.n_tracks * self.n_models, 4, 4)))

    def _refresh_buffers(self, old: np.ndarray) -> None:
        """Resize the per-track buffers and recompute the mixture after the state changed.

        Args:
            old: Mask over the current tracks of those whose last log-likelihood and NIS are
                kept; the others (new tracks) get NaN.
        """
        self._flush()
        n, m = self.n_tracks, self.n_models
        log_lik, nis = np.full((n, m), np.nan), np.full((n, m), np.nan)
        log_lik[old], nis[old] = self._log_lik, self._nis
        self._log_lik, self._nis = log_lik, nis
        self._x_mix, self._P_mix = np.empty((n, 4)), np.empty((n, 4, 4))
        combine_kernel(np.exp(self.state.log_w), self.state.x.reshape(-1, 4),
                       self.state.P.reshape(-1, 4, 4), self._x_mix, self._P_mix)
        self._prior = (np.empty((n * m, 4)), np.empty((n * m, 4, 4)))

    @property
    def starts(self) -> np.ndarray:
        """Per-track, per-model maneuver start ``(n, M)`` [m] (unused by constant velocity)."""
        return _readonly(self._params[:, :, 3])

    def set_starts(self, starts: np.ndarray) -> None:
        """Re-anchor the maneuvers: set each track's and model's start position.

        Args:
            starts: Start positions ``(n, M)`` [m] along the lane.

        Raises:
            ValueError: If the shape is wrong or a value is not finite.
        """
        starts = check.finite("starts", check.float_array(
            "starts", starts, [(self.n_tracks, self.n_models)]))
        self._params = self._params.copy()
        self._params[:, :, 3] = starts

    def set_lane_geometry(self, geometry: np.ndarray) -> None:
        """Set each track's and model's lane geometry (lane-target models).

        The geometry is a lane's on the road's map (:mod:`behavior_id.core.roads.lane_map`).

        Args:
            geometry: ``(n, M, 4)``: the origin lane's centre ``start`` [m], the target's offset
                ``amplitude`` [m] from it, and the target's ``slope`` [-] and ``bend`` [1/m].

        Raises:
            ValueError: If the shape is wrong or a value is not finite.
        """
        geometry = check.finite("geometry", check.float_array(
            "geometry", geometry, [(self.n_tracks, self.n_models, 4)]))
        self._params = self._params.copy()
        self._params[:, :, [3, 1, 7, 8]] = geometry

    def set_log_weights(self, log_w: np.ndarray) -> None:
        """Replace the model log-weights, e.g. after a maneuver hands its weight to another.

        Args:
            log_w: Log-weights ``(n, M)`` whose weights sum to one per track.

        Raises:
            ValueError: If the shape is wrong, a value is NaN or a row does not sum to one.
        """
        self._flush()
        log_w = check.float_array("log_w", log_w, [(self.n_tracks, self.n_models)])
        total = np.exp(log_w).sum(axis=1)
        if np.isnan(log_w).any() or not np.allclose(total, 1.0, rtol=0, atol=1e-9):
            raise ValueError(f"log_w rows must be log-weights summing to one; got sums "
                             f"{check.show(total)}")
        self.state = BankState(x=self.state.x, P=self.state.P, log_w=log_w.copy())
        self._refresh_buffers(np.ones(self.n_tracks, dtype=bool))

    def restart_models(self, mask: np.ndarray) -> None:
        """Restart chosen filters from their track's combined estimate, eqs (4)-(5).

        ``x_ij = x_i``, ``P_ij = P_i`` where ``mask[i, j]``; the weights are left alone. This is
        IMM's mixing step taken for those filters only: a filter whose model was wrong for a
        while lags the vehicle, and restarting it lets its model be judged from the best
        estimate now.

        Args:
            mask: Boolean ``(n, M)``.

        Raises:
            ValueError: If the shape is wrong.
        """
        self._flush()
        mask = np.asarray(mask)
        if mask.shape != (self.n_tracks, self.n_models) or mask.dtype != bool:
            raise ValueError(f"mask must be boolean of shape ({self.n_tracks}, "
                             f"{self.n_models}); got {mask.dtype} {mask.shape}")
        if not mask.any():
            return
        x, P = self.state.x.copy(), self.state.P.copy()
        rows, cols = np.nonzero(mask)
        x[rows, cols] = self._x_mix[rows]
        P[rows, cols] = self._P_mix[rows]
        self.state = BankState(x=x, P=P, log_w=self.state.log_w)
        self._refresh_buffers(np.ones(self.n_tracks, dtype=bool))

    @property
    def model_params(self) -> np.ndarray:
        """Packed model parameters per track and model ``(n, M, 9)``."""
        return _readonly(self._params)

    # -- reading --------------------------------------------------------------------------------

    @property
    def n_tracks(self) -> int:
        """Number of tracks n."""
        if self._buf is not None:
            return self._x_mix.shape[0]
        return self._state.log_w.shape[0]

    @property
    def n_models(self) -> int:
        """Number of models M."""
        return len(self.models)

    @property
    def model_names(self) -> tuple[str, ...]:
        """Model names, in the order of the weight columns."""
        return tuple(model.name for model in self.models)

    @property
    def weights(self) -> np.ndarray:
        """Model weights ``(n, M)``, in the order of ``models``."""
        return np.exp(self.log_weights)

    @property
    def maneuver_weights(self) -> np.ndarray:
        """Weights per maneuver ``(n, 3)``: straight, left, right (:data:`MANEUVERS`).

        Each maneuver's is the sum of its models' weights (models are named by maneuver; a
        bank may hold two lane-keeping models, say). With one model per maneuver in that order
        it is :attr:`weights` exactly.
        """
        w = self.weights
        if self.model_names == MANEUVERS:
            return w
        out = np.zeros((self.n_tracks, len(MANEUVERS)))
        for j, name in enumerate(self.model_names):
            if name in MANEUVERS:
                out[:, MANEUVERS.index(name)] += w[:, j]
        return out

    @property
    def log_weights(self) -> np.ndarray:
        """Model log-weights ``(n, M)``."""
        if self._buf is not None:
            return self._soa_view("log_w")
        return _readonly(self._state.log_w)

    @property
    def model_x(self) -> np.ndarray:
        """Per-model state estimates ``(n, M, 4)``."""
        if self._buf is not None:
            return self._soa_view("model_x")
        return _readonly(self._state.x)

    @property
    def model_P(self) -> np.ndarray:
        """Per-model covariances ``(n, M, 4, 4)``."""
        if self._buf is not None:
            return self._soa_view("model_P")
        return _readonly(self._state.P)

    @property
    def log_likelihood(self) -> np.ndarray:
        """Per-model measurement log-likelihoods ``(n, M)`` of the last step (NaN if none)."""
        if self._buf is not None:
            return self._soa_view("log_lik")
        return _readonly(self._log_lik)

    @property
    def nis(self) -> np.ndarray:
        """Per-model normalised innovation squared ``(n, M)`` of the last step (NaN if none)."""
        if self._buf is not None:
            return self._soa_view("nis")
        return _readonly(self._nis)

    @property
    def x(self) -> np.ndarray:
        """Combined state estimate ``(n, 4)``, eq. (4)."""
        if self._buf is not None:
            return self._x_view
        return _readonly(self._x_mix)

    @property
    def P(self) -> np.ndarray:
        """Combined covariance ``(n, 4, 4)``, eq. (5)."""
        if self._buf is not None:
            return self._P_view
        return _readonly(self._P_mix)
