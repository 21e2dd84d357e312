"""Benchmark: what the observer, its banks and the risk assessment add to a bare highway-env step.

Three environments run in the same process on the same seed, alternating, each timed as the
best of several repeats, with every vehicle in sensor range: highway-env alone, with the
observer (banks), and with the observer and the risk of every (ego, other) pair. highway-env's
own step is the reference, so the overheads are ratios measured side by side.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import pandas as pd

from behavior_id.adapters.highway.observer import ManeuverObserver
from behavior_id.core.risk.pair_risk import RiskSettings
from behavior_id.core.tracking.measurement_noise import NoiseModel
from behavior_id.runtime.atomic_io import write_csv
from behavior_id.runtime.peak_memory import peak_rss_mib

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


def _environments(count: int) -> dict[str, gym.Env]:
    """highway-v0 with ``count`` vehicles: bare, observed (banks), observed with risk."""
    config = {"vehicles_count": count, "simulation_frequency": 10, "policy_frequency": 10,
              "duration": 10_000}
    return {"bare": gym.make("highway-v0", config=config),
            "observed": ManeuverObserver(gym.make("highway-v0", config=config),
                                         noise=NoiseModel(0.05), sensor_range=1e6),
            "risk": ManeuverObserver(gym.make("highway-v0", config=config),
                                     noise=NoiseModel(0.05), sensor_range=1e6,
                                     risk=RiskSettings())}


def footprint(kind: str, count: int, steps: int) -> None:
    """Build one environment of :func:`_environments` and step it, for its memory."""
    env = _environments(count)[kind]
    _seconds(env, steps)


def run_observer_benchmark(vehicles: Sequence[int], steps: int, out_dir: str | Path
                           ) -> pd.DataFrame:
    """Time ``steps`` steps of highway-v0 with and without the observer for each vehicle count.

    Returns:
        One row per vehicle count: milliseconds per step of each, the overheads [%] and the
        peak resident memory of each environment stepped in a fresh process [MiB].
    """
    rows = []
    for count in vehicles:
        envs = _environments(count)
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
                     "risk_overhead_pct": 100 * (best["risk"] / best["bare"] - 1),
                     **{f"{name}_peak_rss_mib": peak_rss_mib(footprint, name, count, steps)
                        for name in envs}})
        for env in envs.values():
            env.close()
    from behavior_id.benchmarks.sumo import cpu_model  # the machine, beside every figure

    table = pd.DataFrame(rows).assign(cpu=cpu_model(), cores=os.cpu_count())
    write_csv(table.round(4), Path(out_dir) / "observer_overhead.csv")
    return table
