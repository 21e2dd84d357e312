"""The benchmark command runs and writes its tables (what it measures is not asserted)."""

import numpy as np
import pandas as pd

from behavior_id.cli import main


def test_benchmark_writes_both_tables(tmp_path):
    assert main(["benchmark", "--sizes", "1", "3", "--steps", "2", "--filterpy-tracks", "2",
                 "--observer-vehicles", "10", "--observer-steps", "2",
                 "--out", str(tmp_path)]) == 0
    bank = pd.read_csv(tmp_path / "bank_throughput.csv")
    assert list(bank["n_tracks"]) == [1, 3]
    assert (bank["bank_vehicle_steps_per_s"] > 0).all()
    np.testing.assert_allclose(bank["speedup"], bank["bank_vehicle_steps_per_s"]
                               / bank["filterpy_vehicle_steps_per_s"], rtol=1e-3)
    np.testing.assert_allclose(bank["mmae_over_imm"], bank["bank_vehicle_steps_per_s"]
                               / bank["imm_vehicle_steps_per_s"], rtol=1e-3)
    observer = pd.read_csv(tmp_path / "observer_overhead.csv")
    assert list(observer["vehicles"]) == [10]
    assert (observer[["bare_ms_per_step", "observed_ms_per_step", "with_risk_ms_per_step"]]
            > 0).all().all()
    np.testing.assert_allclose(observer["risk_overhead_pct"], 100 * (
        observer["with_risk_ms_per_step"] / observer["bare_ms_per_step"] - 1), atol=0.05)
