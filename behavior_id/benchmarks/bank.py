"""Benchmark: vehicle-steps per second of the batched bank against a per-track filterpy loop.

One vehicle-step is one track advanced by all M filters (predict and update), the weight update
and the combination of eqs (4)-(5). Both implementations run side by side in the same process,
on the same measurements, so their ratio is meaningful on a shared, noisy machine; each is
timed as the best of several repeats, each from a built bank after its first two steps
(construction, compilation, the soa kernel's first conversion and the first allocation of its
second buffer are not vehicle-steps). The
batched IMM (:mod:`behavior_id.core.filters.imm`, its mixing in numpy before the same kernels)
is timed in the same run, so MMAE's cost against IMM's is a ratio too.

filterpy is an optional dependency (the ``bench`` and ``test`` extras); without it the
benchmark stops at once with one line (exit code 2) that says how to install it.

The filterpy loop costs the same per track whatever n is (its filters are independent Python
objects), so at large n it is timed on a subset of ``filterpy_tracks`` tracks. Half of that
loop's time is ``scipy.stats.multivariate_normal.logpdf``, so a lean loop whose filters take
the likelihood in closed form is timed too: the ratio to it is the one that does not flatter
the bank.

The bank runs each of its kernels (:data:`~behavior_id.core.filters.mmae_bank.KERNELS`) in the
same run: the unfused kernels (``unfused_*``, the bank's default and the bank before issue 17),
the fused pass (``fused_*``, :mod:`behavior_id.core.filters.fused_step`) and the
structure-of-arrays step (``soa_*``, :mod:`behavior_id.core.filters.soa_step`), the last two
on one thread and on all of numba's threads (``numba.set_num_threads``; they thread from
``PARALLEL_TRACKS`` and ``SOA_PARALLEL_TRACKS`` tracks on). ``bank_*`` is the soa step on all
threads. The phase shares ``*_pct`` are of the unfused kernels, each timed alone
against the unfused step: the fused passes have no phases to time.

:func:`run_crossover` times the soa kernel's serial pass against its threaded one (on one
thread and on all) at small ``n``, the measurement behind ``SOA_PARALLEL_TRACKS``.

What a second thread can give depends on the machine at the time: on the project's 2-core VM a
compute-bound vectorised loop (:func:`thread_scaling`, no memory traffic to speak of) ran on
two threads at times 1.36-1.45 times and at times 1.95-2.03 times its speed on one (the two
virtual cores sharing one physical core's units, presumably, or not). Each row therefore has
``probe_threads_over_1thread``, that loop's ratio measured right after the row's banks, to
read the bank's own thread ratio against.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numba
import numpy as np
import pandas as pd

from behavior_id.config.loading import ConfigError

try:
    from filterpy.kalman import KalmanFilter, MMAEFilterBank
except ModuleNotFoundError as error:
    raise ConfigError("the benchmark times a filterpy loop, and filterpy is not installed "
                      "(pip install -e \".[bench]\")") from error

from behavior_id.core.filters import soa_step
from behavior_id.core.filters.imm import IMMBank, transition_matrix
from behavior_id.core.filters.kalman import predict_kernel, update_kernel
from behavior_id.core.filters.mixture import combine_kernel, log_weights_kernel
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.lane_change import SinusoidalLaneChange
from behavior_id.core.models.motion_model import N_PARAMS, MotionModel
from behavior_id.core.tracking.bank_recipes import maneuver_models
from behavior_id.runtime.atomic_io import write_csv
from behavior_id.runtime.peak_memory import baseline_mib, peak_rss_mib

DT = 0.1
MODELS: list[MotionModel] = maneuver_models(3.7, 150.0)
Q = 1e-3 * np.eye(4)
R = 2.5e-3 * np.eye(2)
X0 = np.array([0.0, 10.0, 0.0, 0.0])
P0 = 1e-2 * np.eye(4)
REPEATS = 3
#: Rounds of :func:`time_banks`: each times every bank variant once.
BANK_ROUNDS = 5
#: Vehicle-steps a bank variant runs at least per round (``steps`` raised at small n): at
#: n = 1, 20 steps of the soa bank last a tenth of a millisecond, and one preemption in
#: a round moved the ratio to the unfused bank between 3.3 and 4.8.
MIN_VEHICLE_STEPS = 2000
IMM_STAY = 0.99


def _lane_change_predict(x: np.ndarray, amplitude: float, length: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Plain-numpy transition and exact Jacobian of a lane change starting at 0 (the baseline)."""
    px, vx, py, vy = x
    u = px + vx * DT
    F = np.array([[1.0, DT, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, DT], [0, 0, 0, 0]])
    vy_next = 0.0
    if 0.0 <= u <= length:
        k = np.pi / length
        vy_next = amplitude * k * vx / 2 * np.sin(k * u)
        F[3, 0] = amplitude / 2 * k * k * vx * np.cos(k * u)
        F[3, 1] = amplitude / 2 * k * (np.sin(k * u) + k * vx * DT * np.cos(k * u))
    return np.array([u, vx, py + vy * DT, vy_next]), F


class _ModelKF(KalmanFilter):
    """filterpy KalmanFilter; the lane-change models override predict with a numpy EKF step."""

    def __init__(self, model: MotionModel) -> None:
        super().__init__(dim_x=4, dim_z=2)
        self.lane_change = model.params[1:3] if isinstance(model, SinusoidalLaneChange) else None
        self.F = np.array([[1.0, DT, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, DT], [0, 0, 0, 1.0]])
        self.x = X0.copy()
        self.P = P0.copy()
        self.Q = Q.copy()
        self.R = R.copy()
        self.H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])

    def predict(self, u=None, B=None, F=None, Q=None) -> None:
        if self.lane_change is None:
            super().predict()  # filterpy's own linear predict
            return
        self.x, F = _lane_change_predict(self.x, *self.lane_change)  # x- = f(x), F = df/dx
        self.P = F @ self.P @ F.T + self.Q  # P- = F P F' + Q


class _LeanKF(_ModelKF):
    """:class:`_ModelKF` with the likelihood in closed form instead of scipy's ``logpdf``."""

    @property
    def likelihood(self) -> float:
        # N(y; 0, S) for the 2 x 2 innovation covariance S: exp(-(y' S^-1 y) / 2) / (2 pi sqrt|S|)
        y, S = self.y, self.S
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        m = (S[1, 1] * y[0] * y[0] - (S[0, 1] + S[1, 0]) * y[0] * y[1]
             + S[0, 0] * y[1] * y[1]) / det
        return max(math.exp(-0.5 * m) / (2.0 * math.pi * math.sqrt(det)), np.finfo(float).tiny)


def _measurements(n: int, steps: int) -> np.ndarray:
    """Noisy positions along the lane ``(steps, n, 2)``, each step's rows contiguous."""
    rng = np.random.default_rng(0)
    t = DT * np.arange(1, steps + 1)
    truth = np.stack([X0[0] + X0[1] * t, np.zeros_like(t)], axis=-1)
    return np.ascontiguousarray((truth + 0.05 * rng.standard_normal((n, steps, 2)))
                                .transpose(1, 0, 2))


def _best_of(fn: Callable[[], None]) -> float:
    best = np.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _bank(kernel: str) -> Callable[[int], MMAEBank]:
    def make(n: int) -> MMAEBank:
        bank = MMAEBank(MODELS, DT, Q, R, X0, P0, n_tracks=n)
        bank.kernel = kernel
        return bank
    return make


_unfused, _fused, _soa = _bank("unfused"), _bank("fused"), _bank("soa")
_mmae = _soa  # the fastest kernel


def _imm(n: int) -> MMAEBank:
    bank = IMMBank(MODELS, DT, Q, R, X0, P0, n_tracks=n,
                   transition=transition_matrix(len(MODELS), IMM_STAY))
    bank.kernel = "fused"  # its mixing leaves the soa buffer every step
    return bank


@numba.njit(cache=True, parallel=True)
def _probe(a, out, reps):
    """Blocks of a 24-term polynomial per entry of ``a``: vectorised arithmetic, nothing else."""
    for b in numba.prange(a.shape[0] // 512):
        for _ in range(reps):
            for i in range(b * 512, b * 512 + 512):
                x, p = a[i], 1.0
                for _ in range(24):
                    p = p * x + 0.5
                out[i] = p + 1e-9 * out[i]


def thread_scaling(rounds: int = 10) -> float:
    """How many times faster a compute-bound loop runs on all of numba's threads than on one.

    The loop (:func:`_probe`, ~1 ms on one thread here) is timed on one thread and on all in
    turn, ``rounds`` times; the ratio is of the best times. On a machine whose cores are all
    its own it is the thread count; on a shared one, what the other cores gave just then.
    """
    a, out = np.linspace(0.1, 0.9, 20 * 512), np.zeros(20 * 512)
    _probe(a, out, 1)  # compiled outside the timing
    best = {1: np.inf, None: np.inf}

    def timed() -> float:
        start = time.perf_counter()
        _probe(a, out, 20)
        return time.perf_counter() - start

    for _ in range(rounds):
        for count in best:
            best[count] = min(best[count], timed() if count is None else _threads(count, timed))
    return best[1] / best[None]


def _threads(count: int, fn: Callable[[], float]) -> float:
    """``fn()`` on ``count`` of numba's threads."""
    threads = numba.get_num_threads()
    numba.set_num_threads(count)
    try:
        return fn()
    finally:
        numba.set_num_threads(threads)


def _time_steps(bank: MMAEBank, z: np.ndarray) -> float:
    """Seconds for ``len(z) - 2`` steps of ``bank``, reading the combined x and P each step.

    The first two steps are not timed: the soa kernel's first conversion to its buffer and the
    first allocation of its second buffer (it then writes over the buffers of the step before
    last) are not vehicle-steps.
    """
    for k in range(2):
        bank.step(z[k])
        bank.x, bank.P  # noqa: B018
    start = time.perf_counter()
    for k in range(2, len(z)):
        bank.step(z[k])
        bank.x, bank.P  # noqa: B018 - the combination is part of a vehicle-step
    return time.perf_counter() - start


def time_banks(n: int, steps: int, variants: dict[str, tuple[Callable[[int], MMAEBank],
                                                               int | None]]) -> dict[str, float]:
    """Seconds for ``steps`` bank steps of ``n`` tracks of each variant, interleaved.

    ``variants`` maps a name to a bank maker and a thread count (``None``: numba's). Each of
    :data:`BANK_ROUNDS` rounds times every variant once, one after the other, each on a new bank
    (:func:`_time_steps`); a variant's time is its best round. Interleaving keeps a ratio of
    two variants honest on a machine whose speed drifts: a slow minute slows the round of
    every variant, not the repeats of one.
    """
    z = _measurements(n, steps + 2)
    best = dict.fromkeys(variants, np.inf)
    for _ in range(BANK_ROUNDS):
        for name, (make, threads) in variants.items():
            bank = make(n)
            seconds = (_time_steps(bank, z) if threads is None else
                       _threads(threads, lambda bank=bank: _time_steps(bank, z)))
            best[name] = min(best[name], seconds)
    return best


def time_bank(n: int, steps: int, make: Callable[[int], MMAEBank] = _mmae) -> float:
    """Seconds for ``steps`` steps of ``n`` tracks of one bank: :func:`time_banks`' best round."""
    return time_banks(n, steps, {"bank": (make, None)})["bank"]


def time_filterpy(n: int, steps: int, lean: bool = False) -> float:
    """Seconds for ``steps`` steps of a loop over ``n`` filterpy MMAEFilterBank objects.

    ``lean``: the filters' likelihood in closed form (:class:`_LeanKF`), not scipy's.
    """
    z = _measurements(n, steps + 1)
    kind = _LeanKF if lean else _ModelKF
    def step(banks: list[MMAEFilterBank], zk: np.ndarray) -> None:
        for bank, zi in zip(banks, zk, strict=True):
            bank.predict()
            bank.update(zi)

    best = np.inf
    for _ in range(REPEATS):  # built and stepped once outside the timing
        banks = [MMAEFilterBank([kind(m) for m in MODELS], [1 / 3] * 3, dim_x=4)
                 for _ in range(n)]
        step(banks, z[0])
        start = time.perf_counter()
        for k in range(1, steps + 1):
            step(banks, z[k])
        best = min(best, time.perf_counter() - start)
    return best


def footprint(kind: str, n: int, steps: int) -> None:
    """Build and step one implementation (``mmae``, ``imm`` or ``filterpy``), for its memory."""
    if kind == "filterpy":
        time_filterpy(n, steps)
    else:
        time_bank(n, steps, {"mmae": _mmae, "imm": _imm}[kind])


def phase_shares(n: int, steps: int) -> dict[str, float]:
    """Share of an unfused bank step spent in each kernel, from timing them one by one."""
    m = len(MODELS)
    bank = MMAEBank(MODELS, DT, Q, R, X0, P0, n_tracks=n)
    z = _measurements(n, 1)[0]
    s = bank.state
    x, P = s.x.reshape(-1, 4), s.P.reshape(-1, 4, 4)
    params = np.ascontiguousarray(np.broadcast_to(np.stack([mm.params for mm in MODELS]),
                                                  (n, m, N_PARAMS))).reshape(-1, N_PARAMS)
    Qm = np.ascontiguousarray(np.broadcast_to(Q, (m, 4, 4)))
    xp, Pp, xu, Pu = np.empty_like(x), np.empty_like(P), np.empty_like(x), np.empty_like(P)
    ll, nis, log_w = np.empty((n, m)), np.empty((n, m)), np.empty((n, m))
    xc, Pc = np.empty((n, 4)), np.empty((n, 4, 4))
    phases = {
        "predict": lambda: predict_kernel(x, P, params, Qm, DT, xp, Pp),
        "update": lambda: update_kernel(xp, Pp, z, R[None], xu, Pu, ll.reshape(-1),
                                        nis.reshape(-1)),
        "weights": lambda: log_weights_kernel(s.log_w, ll, 0.0, log_w),
        "combine": lambda: combine_kernel(np.exp(log_w), xu, Pu, xc, Pc),
    }
    seconds = {name: _best_of(lambda f=f: [f() for _ in range(steps)]) for name, f in
               phases.items()}
    total = time_bank(n, steps, _unfused)
    shares = {f"{name}_pct": 100.0 * t / total for name, t in seconds.items()}
    shares["other_pct"] = 100.0 - sum(shares.values())
    return shares


def run_benchmark(sizes: Sequence[int], steps: int, filterpy_tracks: int,
                  out_dir: str | Path) -> pd.DataFrame:
    """Measure both implementations at each size and write ``bank_throughput.csv``.

    Args:
        sizes: Numbers of tracks n.
        steps: Steps per timed repeat.
        filterpy_tracks: Largest number of tracks timed in the filterpy loop.
        out_dir: Output folder.

    Returns:
        One row per size with the rates (each kernel, the fast ones on one thread and on all,
        IMM, the filterpy loop and the lean one), their ratios, the unfused bank's phase
        shares and the peak resident memory of each implementation, each in a fresh process
        (:mod:`behavior_id.runtime.peak_memory`; ``baseline_rss_mib`` is such a process that only
        imports this module).
    """
    rows = []
    baseline = baseline_mib(__name__)
    threads = numba.get_num_threads()
    for n in sizes:
        timed = min(n, filterpy_tracks)
        reference = timed * steps / time_filterpy(timed, steps)
        lean = timed * steps / time_filterpy(timed, steps, lean=True)
        # interleaved: each kernel beside the others, on 1 thread and on all, round by round;
        # at small n more steps, so that a round is not over in a fraction of a millisecond
        bank_steps = max(steps, MIN_VEHICLE_STEPS // n)
        seconds = time_banks(n, bank_steps, {
            "unfused": (_unfused, None), "fused_1thread": (_fused, 1), "fused": (_fused, None),
            "soa_1thread": (_soa, 1), "soa": (_soa, None), "imm": (_imm, None)})
        probe = thread_scaling()  # what a second thread could give, just after the banks
        rate = {name: n * bank_steps / t for name, t in seconds.items()}
        imm = rate["imm"]
        ours = rate["soa"]
        rows.append({"n_tracks": n, "models": len(MODELS), "steps": bank_steps,
                     "bank_vehicle_steps_per_s": ours,
                     "filterpy_vehicle_steps_per_s": reference,
                     "filterpy_tracks_timed": timed, "speedup": ours / reference,
                     **phase_shares(n, steps), "imm_vehicle_steps_per_s": imm,
                     "mmae_over_imm": rate["fused"] / imm, "baseline_rss_mib": baseline,
                     "bank_peak_rss_mib": peak_rss_mib(footprint, "mmae", n, steps),
                     "imm_peak_rss_mib": peak_rss_mib(footprint, "imm", n, steps),
                     "filterpy_peak_rss_mib": peak_rss_mib(footprint, "filterpy", timed, steps),
                     "threads": threads, "probe_threads_over_1thread": probe,
                     "unfused_vehicle_steps_per_s": rate["unfused"],
                     **{f"{name}_vehicle_steps_per_s": rate[name]
                        for name in ("fused_1thread", "fused", "soa_1thread", "soa")},
                     **{f"{name}_over_unfused": rate[name] / rate["unfused"]
                        for name in ("fused_1thread", "fused", "soa_1thread", "soa")},
                     "lean_filterpy_vehicle_steps_per_s": lean,
                     "speedup_over_lean": ours / lean,
                     "speedup_1thread_over_lean": rate["soa_1thread"] / lean})
    from behavior_id.benchmarks.sumo import cpu_model  # the machine, beside every figure

    table = pd.DataFrame(rows).assign(cpu=cpu_model(), cores=os.cpu_count(),
                                      threading_layer=numba.threading_layer())
    write_csv(table.round(4), Path(out_dir) / "bank_throughput.csv")
    return table


def run_crossover(sizes: Sequence[int], steps: int, out_dir: str | Path) -> pd.DataFrame:
    """Time the soa kernel's serial loop against its threaded one; write ``soa_crossover.csv``.

    The kernels are called directly on a bank's buffer (no Python around them), so the
    table shows from how many tracks the threaded kernel (a thread launch per step, blocks
    split over the threads) pays, on one thread and on all: ``SOA_PARALLEL_TRACKS``.

    Args:
        sizes: Numbers of tracks n.
        steps: Kernel calls per timed repeat.
        out_dir: Output folder.
    """
    rows = []
    threads = numba.get_num_threads()
    for n in sizes:
        bank = _soa(n)
        z = _measurements(n, 1)[0]
        bank.step(z)
        args = (bank._buf, np.empty_like(bank._buf), np.empty((n, 4)), np.empty((n, 4, 4)),
                bank._tp, bank._constants, z, soa_step.new_scratch(bank.n_models, n))

        variants = {"serial": (soa_step.soa_step, None),
                    "one": (soa_step.soa_step_parallel, 1),
                    "every": (soa_step.soa_step_parallel, None)}
        best = dict.fromkeys(variants, np.inf)
        for kernel, _ in variants.values():
            kernel(*args)  # compiled outside the timing
        for _ in range(BANK_ROUNDS):  # interleaved, as time_banks
            for name, (kernel, count) in variants.items():
                def calls(kernel: Callable[..., int] = kernel, args: tuple = args) -> float:
                    start = time.perf_counter()
                    for _ in range(steps):
                        kernel(*args)
                    return time.perf_counter() - start
                best[name] = min(best[name], calls() if count is None else _threads(count, calls))
        serial, one, every = (n * steps / best[name] for name in ("serial", "one", "every"))
        rows.append({"n_tracks": n, "serial_vehicle_steps_per_s": serial,
                     "threaded_1thread_vehicle_steps_per_s": one,
                     "threaded_vehicle_steps_per_s": every, "threads": threads,
                     "threaded_1thread_over_serial": one / serial,
                     "threaded_over_serial": every / serial})
    from behavior_id.benchmarks.sumo import cpu_model

    table = pd.DataFrame(rows).assign(cpu=cpu_model(), cores=os.cpu_count(),
                                      threading_layer=numba.threading_layer())
    write_csv(table.round(4), Path(out_dir) / "soa_crossover.csv")
    return table
