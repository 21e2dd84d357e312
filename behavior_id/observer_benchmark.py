"""Benchmark: what the observer, its banks and the risk assessment add to a bare highway-env step.

Three environments run in the same process on the same seed, alternating, each timed as the
best of several repeats, with every vehicle in sensor range: highway-env alone, with the
observer (banks), and with the observer and the risk of every (ego, other) pair. highway-env's
own step is the reference, so the overheads are ratios measured side by side.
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
from behavior_id.core.pair_risk import RiskSettings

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
        One row per vehicle count: milliseconds per step of each and the overheads [%].
    """
    rows = []
    for count in vehicles:
        config = {"vehicles_count": count, "simulation_frequency": 10, "policy_frequency": 10,
                  "duration": 10_000}
        bare = gym.make("highway-v0", config=config)
        envs = {"bare": bare,
                "observed": ManeuverObserver(gym.make("highway-v0", config=config),
                                             noise=NoiseModel(0.05), sensor_range=1e6),
                "risk": ManeuverObserver(gym.make("highway-v0", config=config),
                                         noise=NoiseModel(0.05), sensor_range=1e6,
                                         risk=RiskSettings())}
        for env in envs.values():
            _seconds(env, 2)  # compile the kernels outside the timing
        best = dict.fromkeys(envs, float("inf"))
        for _ in range(REPEATS):
            for name, env in envs.items():
                best[name] = min(best[name], _seconds(env, steps))
        rows.append({"vehicles": count, "steps": steps,
                     "bare_ms_per_step": 1e3 * best["bare"] / steps,
                     "observed_ms_per_step": 1e3 * best["observed"] / steps,
                     "with_risk_ms_per_step": 1e3 * best["risk"] / steps,
                     "overhead_pct": 100 * (best["observed"] / best["bare"] - 1),
                     "risk_overhead_pct": 100 * (best["risk"] / best["bare"] - 1)})
    table = pd.DataFrame(rows)
    write_csv(table.round(4), Path(out_dir) / "observer_overhead.csv")
    return table
