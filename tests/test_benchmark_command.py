"""The benchmark command writes its tables (the timings themselves are not asserted)."""

import os
import subprocess
import sys

import numpy as np
import pandas as pd

from behavior_id.cli import main
from behavior_id.core.filters import threading_layer
from behavior_id.runtime.peak_memory import baseline_mib, peak_rss_mib


def hold(mib: int) -> None:
    block = np.ones(mib * 2**20 // 8)  # touched, so resident
    assert block.sum() > 0


def test_peak_memory_sees_an_allocation_in_a_fresh_process():
    base = baseline_mib(__name__)
    assert peak_rss_mib(hold, 200) - base > 180
    assert peak_rss_mib(hold, 1) - base < 60


def test_benchmark_writes_both_tables(tmp_path):
    assert main(["benchmark", "--sizes", "1", "3", "--steps", "2", "--filterpy-tracks", "2",
                 "--crossover-sizes", "1", "4",
                 "--observer-vehicles", "10", "--observer-steps", "2", "--sweep-cells", "2",
                 "--replay-tracks", "20", "--sumo-vehicles", "10", "--sumo-seconds", "2",
                 "--out", str(tmp_path)]) == 0
    bank = pd.read_csv(tmp_path / "bank_throughput.csv")
    assert list(bank["n_tracks"]) == [1, 3]
    assert (bank.filter(like="vehicle_steps_per_s") > 0).all().all()
    assert (bank["probe_threads_over_1thread"] > 0.2).all()  # the machine's thread scaling
    np.testing.assert_allclose(bank["speedup"], bank["bank_vehicle_steps_per_s"]
                               / bank["filterpy_vehicle_steps_per_s"], rtol=1e-3)
    np.testing.assert_allclose(bank["mmae_over_imm"], bank["fused_vehicle_steps_per_s"]
                               / bank["imm_vehicle_steps_per_s"], rtol=1e-3)
    np.testing.assert_allclose(bank["bank_vehicle_steps_per_s"],
                               bank["soa_vehicle_steps_per_s"])  # the fastest kernel's
    for kernel in ("fused_1thread", "fused", "soa_1thread", "soa"):
        np.testing.assert_allclose(bank[f"{kernel}_over_unfused"],
                                   bank[f"{kernel}_vehicle_steps_per_s"]
                                   / bank["unfused_vehicle_steps_per_s"], rtol=1e-3)
    crossover = pd.read_csv(tmp_path / "soa_crossover.csv")
    assert list(crossover["n_tracks"]) == [1, 4]
    np.testing.assert_allclose(crossover["threaded_over_serial"],
                               crossover["threaded_vehicle_steps_per_s"]
                               / crossover["serial_vehicle_steps_per_s"], rtol=1e-3, atol=1e-4)
    assert set(crossover["cores"]) == {os.cpu_count()}
    assert set(bank["threading_layer"]) == set(crossover["threading_layer"]) == {
        threading_layer.CHOSEN}  # the layer the kernels ran on, beside the figures
    observer = pd.read_csv(tmp_path / "observer_overhead.csv")
    assert list(observer["vehicles"]) == [10]
    assert (observer[["bare_ms_per_step", "observed_ms_per_step", "with_risk_ms_per_step"]]
            > 0).all().all()
    np.testing.assert_allclose(observer["risk_overhead_pct"], 100 * (
        observer["with_risk_ms_per_step"] / observer["bare_ms_per_step"] - 1), atol=0.05)
    memory = ["bare_peak_rss_mib", "observed_peak_rss_mib", "risk_peak_rss_mib"]
    assert (observer[memory] > 50).all().all()
    assert (bank[["bank_peak_rss_mib", "filterpy_peak_rss_mib"]] > 50).all().all()
    sweep = pd.read_csv(tmp_path / "sweep_speedup.csv")
    assert list(sweep["workers"]) == [1, 2]
    np.testing.assert_allclose(sweep["speedup"], sweep["seconds"].iloc[0] / sweep["seconds"],
                               rtol=1e-3)
    assert sweep["worker_peak_rss_mib"].iloc[1] > 50
    replay = pd.read_csv(tmp_path / "replay_throughput.csv")
    assert list(replay["case"]) == ["every table", "without tracks.csv"]
    np.testing.assert_allclose(replay["vehicle_steps_per_s"],
                               replay["vehicle_steps"] / replay["seconds"], rtol=1e-3)
    assert (replay["vehicle_steps"] == 20 * 600).all()
    sumo = pd.read_csv(tmp_path / "sumo_benchmark.csv")
    assert set(sumo["vehicles"]) == {10} and (sumo.filter(like="real_time").to_numpy() > 0).all()


WITHOUT_FILTERPY = ("import sys; sys.modules['filterpy'] = None; "
                    "from behavior_id.cli import main; sys.exit(main(sys.argv[1:]))")


def test_benchmark_without_filterpy_says_so_in_one_line(tmp_path):
    out = tmp_path / "bench"
    done = subprocess.run([sys.executable, "-c", WITHOUT_FILTERPY, "benchmark", "--out",
                           str(out)], capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.splitlines() == [
        'behavior-id: error: the benchmark times a filterpy loop, and filterpy is not '
        'installed (pip install -e ".[bench]")']
    assert not out.exists()
