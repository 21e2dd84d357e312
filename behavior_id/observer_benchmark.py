"""Benchmark: what the observer and its banks add to a bare highway-env step.

Both run in the same process on the same seed, alternating, each timed as the best of several
repeats, with every vehicle in sensor range. highway-env's own step is the reference, so the
overhead is a ratio measured side by side.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import pandas as pd

from behavior_id.adapters.highway_observer import ManeuverObserver
from behavior_id.atomic_io import write_csv
from behavior_id.core.measurement_noise import NoiseModel

REPEATS = 3


def _seconds(env: gym.Env, steps: int) -> float:
    env.reset(seed=0)
    idle = env.unwrapped.action_type.actions_indexes["IDLE"]
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(idle)
        if terminated or truncated:
            env.reset(seed=0)
    return time.perf_counter() - start


def run_observer_benchmark(vehicles: Sequence[int], steps: int, out_dir: str | Path
                           ) -> pd.DataFrame:
    """Time ``steps`` steps of highway-v0 with and without the observer for each vehicle count.

    Returns:
        One row per vehicle count: seconds per step of both and the observer's overhead [%].
    """
    rows = []
    for count in vehicles:
        config = {"vehicles_count": count, "simulation_frequency": 10, "policy_frequency": 10,
                  "duration": 10_000}
        bare = gym.make("highway-v0", config=config)
        observed = ManeuverObserver(gym.make("highway-v0", config=config),
                                    noise=NoiseModel(0.05), sensor_range=1e6)
        _seconds(observed, 2)  # compile the kernels outside the timing
        best = {"bare": float("inf"), "observed": float("inf")}
        for _ in range(REPEATS):
            best["bare"] = min(best["bare"], _seconds(bare, steps))
            best["observed"] = min(best["observed"], _seconds(observed, steps))
        rows.append({"vehicles": count, "steps": steps,
                     "bare_ms_per_step": 1e3 * best["bare"] / steps,
                     "observed_ms_per_step": 1e3 * best["observed"] / steps,
                     "overhead_pct": 100 * (best["observed"] / best["bare"] - 1)})
    table = pd.DataFrame(rows)
    write_csv(table.round(4), Path(out_dir) / "observer_overhead.csv")
    return table
