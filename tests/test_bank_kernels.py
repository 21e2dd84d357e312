"""The fused and structure-of-arrays bank steps against the unfused reference kernels."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import helpers
import numpy as np
import pandas as pd
import pytest

import behavior_id.core.filters.mmae_bank as mmae_bank
from behavior_id.core.filters import soa_step
from behavior_id.core.filters.imm import IMMBank, transition_matrix
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.constant_velocity import ConstantVelocity
from behavior_id.core.models.lane_change import SinusoidalLaneChange
from behavior_id.core.models.lane_target import LaneTarget

DT = 0.1
KEYS = ("weights", "log_weights", "x", "P", "model_x", "model_P", "log_likelihood", "nis")


def every_model_kind():
    """Constant velocity, the three sinusoid Jacobians, lane targets, and braking."""
    return [ConstantVelocity(),
            SinusoidalLaneChange("left", 3.7, 60.0, 0.0),
            SinusoidalLaneChange("right", 3.7, 60.0, 2.0, jacobian_form="printed"),
            SinusoidalLaneChange("left", 3.7, 60.0, 1.0, jacobian_form="printed_unshifted"),
            LaneTarget("straight", 3.7, 0.4, 1.2),
            LaneTarget("left", 3.7, 0.4, 1.2, centre=0.5),
            LaneTarget("right", 3.7, 0.3, 0.9, acceleration=-4.0)]


def random_bank(rng, n, floor, kind="mmae", kernel="fused"):
    models = every_model_kind()
    m = len(models)
    x0 = np.array([0.0, 10.0, 0.0, 0.0]) + rng.normal(0.0, [2.0, 1.0, 0.5, 0.2], (n, 4))
    P0 = np.stack([helpers.random_spd(rng, 4, 0.5) for _ in range(n)])
    Q = np.stack([helpers.random_spd(rng, 4, 1e-2) for _ in range(m)])
    R = helpers.random_spd(rng, 2, 0.05)
    if kind == "imm":
        bank = IMMBank(models, DT, Q, R, x0, P0, transition=transition_matrix(m, 0.95))
        bank.kernel = kernel  # opt-in (mmae_bank.KERNEL)
        return bank
    bank = MMAEBank(models, DT, Q, R, x0, P0, weight_floor=floor)
    geometry = np.asarray(bank.model_params)[:, :, [3, 1, 7, 8]].copy()
    lane_target = [j for j, model in enumerate(models) if isinstance(model, LaneTarget)]
    geometry[:, lane_target, 2] = rng.normal(0.0, 0.05, (n, len(lane_target)))  # slope
    geometry[:, lane_target, 3] = rng.normal(0.0, 1e-3, (n, len(lane_target)))  # bend
    bank.set_lane_geometry(geometry)
    bank.kernel = kernel  # opt-in (mmae_bank.KERNEL)
    return bank


def run(bank, z):
    out = []
    for zk in z:
        bank.step(zk)
        out.append({key: np.array(getattr(bank, key)) for key in KEYS})
    return out


def measurements(rng, n, steps):
    z = np.stack([rng.normal([10.0 * DT * k, 0.0], [1.0, 0.6], (n, 2))
                  for k in range(1, steps + 1)])
    z[rng.random((steps, n)) < 0.1] = np.nan  # 10 % missing rows
    return z


#: Agreement with the unfused kernels: the fused step does their arithmetic (the combination's
#: weights from a compiled exp); the soa step normalises the weights by one division.
RTOL = {"fused": 1e-12, "soa": 1e-10}


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("floor", [0.0, 1e-3])
@pytest.mark.parametrize("kernel", ["fused", "soa"])
@pytest.mark.parametrize(("kind", "n"), [("mmae", 600), ("mmae", 60), ("mmae", 1),
                                         ("imm", 60), ("imm", 1)])
def test_the_fast_steps_equal_the_unfused_kernels(seed, floor, kind, kernel, n, monkeypatch):
    # 600 tracks: two soa blocks, in a buffer with padding columns (soa_step.columns); 60:
    # one block, threaded; 1: the serial kernel. Not IMM at 600: over 40 steps its mixing
    # amplifies the last bits of a few of the 600 tracks past 1e-10 (up to a relative 3e-9
    # in model_P); the soa kernel before its vectorisation failed that case too (1.9e-10 in
    # its first key). The blocks are the same as MMAE's.
    monkeypatch.setattr(mmae_bank, "SOA_PARALLEL_TRACKS", 10)
    rng = np.random.default_rng(seed)
    z = measurements(rng, n, 40)
    unfused = random_bank(np.random.default_rng(seed), n, floor, kind, "unfused")
    fast = random_bank(np.random.default_rng(seed), n, floor, kind, kernel)
    for got, want in zip(run(fast, z), run(unfused, z), strict=True):
        for key in KEYS:
            np.testing.assert_allclose(got[key], want[key], rtol=RTOL[kernel],
                                       atol=RTOL[kernel], err_msg=key)


def test_the_soa_kernel_follows_every_change_to_the_bank():
    """Tracks added and dropped, weights set, filters restarted, maneuvers re-anchored and
    lane geometry set between soa steps: the soa bank still equals the unfused one."""
    rng = np.random.default_rng(7)
    banks = [random_bank(np.random.default_rng(7), 30, 1e-3, kernel=k)
             for k in ("unfused", "soa")]
    z = measurements(rng, 40, 12)

    def compare():
        want, got = ({key: np.array(getattr(b, key)) for key in KEYS} for b in banks)
        for key in KEYS:
            np.testing.assert_allclose(got[key], want[key], rtol=1e-10, atol=1e-10,
                                       err_msg=key)

    changes = [
        lambda b: b.add_tracks(np.tile([0.5, 9.0, 0.1, 0.0], (10, 1)), 0.3 * np.eye(4)),
        lambda b: b.keep_tracks(np.arange(b.n_tracks) % 4 != 1),
        lambda b: b.set_log_weights(np.log(np.full(b.log_weights.shape, 1 / b.n_models))),
        lambda b: b.restart_models(np.arange(b.n_tracks * b.n_models).reshape(
            b.n_tracks, b.n_models) % 5 == 0),
        lambda b: b.set_starts(np.asarray(b.starts) + 1.5),
        lambda b: b.set_lane_geometry(np.asarray(b.model_params)[:, :, [3, 1, 7, 8]] * 1.01),
    ]
    for k, change in enumerate(changes):
        for bank in banks:
            bank.step(z[2 * k, :bank.n_tracks])
            bank.step(z[2 * k + 1, :bank.n_tracks])
        compare()
        for bank in banks:
            change(bank)
        compare()


def test_the_soa_kernel_refuses_a_bad_row_and_keeps_its_state():
    bank = random_bank(np.random.default_rng(0), 5, 0.0, kernel="soa")
    bank.step(np.zeros((5, 2)))
    before = {key: np.array(getattr(bank, key)) for key in KEYS}
    z = np.zeros((5, 2))
    z[3, 1] = np.inf
    with pytest.raises(ValueError, match="z row 3 must be finite or all NaN"):
        bank.step(z)
    for key in KEYS:
        np.testing.assert_array_equal(getattr(bank, key), before[key], err_msg=key)
    with pytest.raises(ValueError, match="kernel must be one of"):
        bank.kernel = "simd"
        bank.step(np.zeros((5, 2)))


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("kernel", ["fused", "soa"])
def test_threads_give_the_serial_numbers_bit_for_bit(seed, kernel, monkeypatch):
    """The threaded (and, soa, vectorised) kernel against the serial one."""
    rng = np.random.default_rng(seed)
    n = 300
    z = rng.normal([1.0, 0.0], [1.0, 0.6], (5, n, 2))
    z[rng.random((5, n)) < 0.1] = np.nan
    results = []
    for threshold in (10**9, 1):
        monkeypatch.setattr(mmae_bank, "PARALLEL_TRACKS", threshold)
        monkeypatch.setattr(mmae_bank, "SOA_PARALLEL_TRACKS", threshold)
        results.append(run(random_bank(np.random.default_rng(seed), n, 1e-3, kernel=kernel), z))
    for got, want in zip(*results, strict=True):
        for key in KEYS:
            np.testing.assert_array_equal(got[key], want[key], err_msg=key)


@pytest.mark.parametrize("kernel", ["fused", "soa"])
def test_an_array_kept_from_a_step_keeps_its_values(kernel):
    bank = random_bank(np.random.default_rng(0), 20, 0.0, kernel=kernel)
    bank.step(np.zeros((20, 2)))
    kept = {key: getattr(bank, key) for key in KEYS}
    copies = {key: np.array(value) for key, value in kept.items()}
    for _ in range(3):
        bank.step(np.ones((20, 2)))
    for key in KEYS:
        np.testing.assert_array_equal(kept[key], copies[key], err_msg=key)


@pytest.mark.parametrize("key", KEYS)
def test_the_soa_kernel_writes_over_only_what_nobody_kept(key):
    """Double buffering: with nothing kept, two buffers alternate; one array kept (the
    others not, so they are written over) keeps its values, as does a DataFrame on it."""
    bank = random_bank(np.random.default_rng(0), 20, 0.0, kernel="soa")
    bank.step(np.zeros((20, 2)))
    buffers = []
    for _ in range(4):
        bank.step(np.ones((20, 2)))
        buffers.append(id(bank._buf))
    assert buffers[0] == buffers[2] and buffers[1] == buffers[3] and buffers[0] != buffers[1]
    kept = getattr(bank, key)
    copy = np.array(kept)
    frame = pd.DataFrame(kept.reshape(len(kept), -1))
    framed = frame.to_numpy(copy=True)
    for k in range(5):
        bank.step(np.full((20, 2), 2.0 + k))
    np.testing.assert_array_equal(kept, copy)
    np.testing.assert_array_equal(frame.to_numpy(), framed)


def step_threaded_bank(n: int, kernel: str) -> np.ndarray:
    """A few threaded steps of a fresh bank (run in a forked worker too)."""
    mmae_bank.PARALLEL_TRACKS = mmae_bank.SOA_PARALLEL_TRACKS = 1
    bank = random_bank(np.random.default_rng(1), n, 0.0, kernel=kernel)
    for _ in range(3):
        bank.step(np.zeros((n, 2)))
    return np.array(bank.x)


@pytest.mark.parametrize("kernel", ["fused", "soa"])
def test_a_forked_worker_steps_threaded_banks_after_its_parent_did(kernel, monkeypatch):
    """The process pool forks its workers; GNU OpenMP would kill them (numba's default here)."""
    monkeypatch.setattr(mmae_bank, "PARALLEL_TRACKS", 1)
    monkeypatch.setattr(mmae_bank, "SOA_PARALLEL_TRACKS", 1)
    want = step_threaded_bank(50, kernel)
    context = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(1, mp_context=context) as pool:
        got = pool.submit(step_threaded_bank, 50, kernel).result(timeout=120)
    np.testing.assert_array_equal(got, want)


def test_the_series_sin_and_cos_match_libm_on_their_range():
    """The soa step's vectorisable sin and cos (Taylor series about pi / 2) against numpy's."""
    half, reach = np.pi / 2, soa_step.SERIES_RANGE
    theta = np.concatenate([np.linspace(half - reach, half + reach, 100_001),
                            [0.0, np.pi, half, np.nextafter(0.0, 1.0), -1e-300]])
    sin, cos = soa_step.series_sin_cos(theta)
    np.testing.assert_allclose(sin, np.sin(theta), rtol=0.0, atol=2e-15)
    np.testing.assert_allclose(cos, np.cos(theta), rtol=0.0, atol=2e-15)


def test_a_lane_change_outside_the_series_range_takes_libm():
    """A short lane change at speed: the printed cos's phase at x lies below the series'
    range (-(pi / L) vx T < pi / 2 - SERIES_RANGE), and the soa step still equals unfused."""
    models = [ConstantVelocity(), SinusoidalLaneChange("left", 3.7, 4.0, 0.0,
                                                       jacobian_form="printed")]
    n = 8
    x0 = np.tile([0.0, 40.0, 0.0, 0.0], (n, 1))
    x0[:, 0] = np.linspace(-3.5, -1.0, n)  # x- - start = x + 4 m in [0, L]: in the window
    banks = []
    for kernel in ("unfused", "soa"):
        bank = MMAEBank(models, DT, 1e-3 * np.eye(4), 1e-2 * np.eye(2), x0, 0.1 * np.eye(4))
        bank.kernel = kernel
        bank.step(x0[:, [0, 2]] + [4.0, 0.1])
        banks.append(bank)
    phase_at_x = np.pi / 4.0 * x0[:, 0]  # the printed entries' phase, (pi / L)(x - start)
    assert (phase_at_x < np.pi / 2 - soa_step.SERIES_RANGE).sum() >= n // 2  # the case is real
    for key in KEYS:
        np.testing.assert_allclose(getattr(banks[1], key), getattr(banks[0], key),
                                   rtol=1e-10, atol=1e-10, err_msg=key)


@pytest.mark.parametrize("form", ["exact", "printed"])
def test_tracks_before_and_past_their_window_equal_unfused(form):
    """Phases far outside the series' range, where the lane change is over (or not begun):
    the soa step takes neither series nor libm values there, and still equals unfused."""
    models = [ConstantVelocity(), SinusoidalLaneChange("left", 3.7, 30.0, 0.0,
                                                       jacobian_form=form)]
    n = 12
    x0 = np.tile([0.0, 30.0, 0.0, 0.0], (n, 1))
    x0[:, 0] = np.concatenate([np.linspace(-200.0, -20.0, n // 2),
                               np.linspace(60.0, 400.0, n // 2)])
    theta = np.pi / 30.0 * (x0[:, 0] + 30.0 * DT)
    assert (abs(theta - np.pi / 2) > soa_step.SERIES_RANGE).all()  # the case is real
    banks = []
    for kernel in ("unfused", "soa"):
        bank = MMAEBank(models, DT, 1e-3 * np.eye(4), 1e-2 * np.eye(2), x0, 0.1 * np.eye(4))
        bank.kernel = kernel
        for k in range(3):
            bank.step(x0[:, [0, 2]] + [3.0 * (k + 1), 0.05 * k])
        banks.append(bank)
    for key in KEYS:
        np.testing.assert_allclose(getattr(banks[1], key), getattr(banks[0], key),
                                   rtol=1e-10, atol=1e-10, err_msg=key)


@pytest.mark.parametrize("n", [64, 512, 1000, 1024, 4096, 10_000])
def test_the_buffer_rows_start_in_different_cache_sets(n):
    """Rows a multiple of 4 KiB apart share the L1 cache's sets; the padded row does not."""
    columns = soa_step.columns(n)
    assert n <= columns <= n + 24
    assert (columns * 8) % 4096 != 0 and (columns // 8) % 2 == 1 and columns % 8 == 0


def test_the_block_kernels_compile_to_vector_code():
    """The generated assembly of one model's filters has packed (SIMD) double multiplies.

    Compiled here afresh (a cached dispatcher keeps no assembly), with the same options.
    """
    import re

    from numba import njit

    bank = random_bank(np.random.default_rng(0), 40, 0.0, kernel="soa")
    bank.step(np.zeros((40, 2)))
    kernel = njit(error_model="numpy", pipeline_class=soa_step.NoAliasCompiler)(
        soa_step._model_block.py_func)
    nb, m = 40, bank.n_models
    scratch = np.empty((6, nb))
    buf = bank._buf
    kernel(buf, np.empty_like(buf), bank._tp, bank._constants, np.zeros(2 * nb), 1, m, 0, nb,
           scratch[0], scratch[1], scratch[2], scratch[3:6])
    asm = "".join(kernel.inspect_asm().values())
    assert re.search(r"\bv?mulpd\b", asm), "no packed double multiply in the model's loops"
