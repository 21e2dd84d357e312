"""Soak run: an hour of simulated highway traffic through the observer, memory sampled.

One highway-v0 episode on an endless road (:mod:`behavior_id.adapters.highway.endless_traffic`): the
ego drives itself with IDM/MOBIL, the observer runs its banks and the risk of every pair, and
every simulated second vehicles far from the ego are towed away and new ones spawned just
outside the sensor's range, so tracks are born and dropped all the time. Every simulated
minute the process's resident memory (current and peak,
:func:`behavior_id.runtime.peak_memory.resident_mib`)
is written with the counts of what the observer
keeps per vehicle.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from behavior_id.runtime.atomic_io import write_csv
from behavior_id.runtime.peak_memory import resident_mib

#: Simulation and observation frequency [Hz].
FREQUENCY = 10


def run_soak(minutes: float, vehicles: int, sensor_range: float, out_dir: str | Path | None,
             *, seed: int = 0, sample_s: float = 60.0, progress: bool = True) -> pd.DataFrame:
    """Run the soak and write ``soak.csv``.

    Args:
        minutes: Simulated minutes.
        vehicles: Vehicles kept on the road besides the ego.
        sensor_range: The ego's sensor range [m].
        out_dir: Output folder (``None``: write nothing).
        seed: Reset seed (the traffic renewal draws from ``default_rng(seed)``).
        sample_s: Simulated seconds between two rows.
        progress: Show a progress bar.

    Returns:
        One row per ``sample_s``: ``minute`` (simulated), ``rss_mib``, ``peak_rss_mib``, ``tracks``,
        ``vehicles_known`` (ids the observer holds), ``noise_walks``,
        ``vehicles_seen`` (ids given so far), ``removed``, ``spawned``, ``ego_crashes`` and
        ``wall_s``.
    """
    from behavior_id.adapters.highway.endless_traffic import make_endless, renew_traffic
    from behavior_id.adapters.highway.observer import ManeuverObserver
    from behavior_id.adapters.highway.traffic_recording import ego_drives_itself, make_env
    from behavior_id.core.risk.pair_risk import RiskSettings
    from behavior_id.core.tracking.measurement_noise import NoiseModel

    env = make_env("highway-v0", {"vehicles_count": vehicles, "lanes_count": 4},
                   {"simulation_frequency": FREQUENCY, "policy_frequency": FREQUENCY,
                    "duration": 60.0 * minutes + 60.0})
    make_endless(env, minutes)
    observer = ManeuverObserver(env, noise=NoiseModel(0.05, 0.05, 0.05),
                                sensor_range=sensor_range, risk=RiskSettings())
    observer.before_observing = lambda: ego_drives_itself(env.unwrapped)
    observer.reset(seed=seed)
    rng = np.random.default_rng(seed)
    steps = round(60 * FREQUENCY * minutes)
    every = max(round(sample_s * FREQUENCY), 1)
    rows, removed, spawned, crashes, start = [], 0, 0, 0, time.perf_counter()
    for k in tqdm(range(1, steps + 1), desc="soak", unit="step", disable=not progress,
                  mininterval=2.0):
        observer.step(None)
        ego = env.unwrapped.vehicle
        if ego.crashed:  # the run goes on: the wreck is cleared, the ego drives on
            crashes += 1
            ego.crashed, ego.speed = False, 20.0
        if k % FREQUENCY == 0:
            out, new = renew_traffic(env, vehicles, sensor_range, sensor_range + 80.0, rng)
            removed, spawned = removed + out, spawned + new
        if k % every == 0:
            rss, peak = resident_mib()
            rows.append({"minute": k / (60 * FREQUENCY), "rss_mib": rss, "peak_rss_mib": peak,
                         **observer.kept(), "removed": removed,
                         "spawned": spawned, "ego_crashes": crashes,
                         "wall_s": time.perf_counter() - start})
    env.close()
    table = pd.DataFrame(rows)
    if out_dir is not None:
        write_csv(table.drop(columns="wall_s").round(1), Path(out_dir) / "soak.csv")
    return table
