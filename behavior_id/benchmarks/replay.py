"""Benchmark: a replay end to end, file in and summary out, on one core.

A road-frame CSV (``docs/road_frame_csv.md``) of synthetic traffic is written once: ``tracks``
vehicles on four 3.5 m lanes, each recorded for ``seconds`` at 10 Hz from a drawn start within
the first 20 s (so that most are in view together), wandering in their lane (a mean-reverting
offset) and, a third of them, changing lanes once (a 5 s cosine ramp). The replay of it
(:func:`behavior_id.cli.replay_file`: reading and checking the file, the truth from positions,
the main bank with 5 cm of white noise, scoring, writing every table and figure) is timed
after one untimed run (the compiled kernels load), as vehicle-steps per second, with and
without ``tracks.csv`` (per track and sample: the table that grows with the file). The CPU
model and core count are in every row; numba runs on one thread.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.benchmarks.sumo import cpu_model
from behavior_id.runtime.atomic_io import write_csv

#: The lanes of the synthetic road.
CENTRES, WIDTH = (0.0, 3.5, 7.0, 10.5), 3.5


def synthetic_traffic(tracks: int, seconds: float, seed: int = 0) -> pd.DataFrame:
    """A road-frame table ``track_id, t, x, y`` of the traffic described above."""
    rng = np.random.default_rng(seed)
    steps = round(seconds * 10)
    k = np.arange(steps)
    start = rng.integers(0, 200, tracks)
    lane = rng.integers(0, len(CENTRES), tracks)
    speed = rng.uniform(20.0, 30.0, tracks)
    x0 = rng.uniform(0.0, 2000.0, tracks)
    offset = np.zeros((tracks, steps))
    for j in range(1, steps):  # e_{k+1} = (1 - T / 2 s) e_k + N(0, 5 cm): wander in the lane
        offset[:, j] = offset[:, j - 1] * (1 - 0.1 / 2.0) + rng.normal(0.0, 0.05, tracks)
    changes = rng.random(tracks) < 1 / 3
    onset = rng.integers(50, max(steps - 80, 51), tracks)
    side = np.where(lane == len(CENTRES) - 1, -1,
                    np.where(lane == 0, 1, rng.choice([-1, 1], tracks)))
    ramp = np.clip((k[None, :] - onset[:, None]) / 50, 0.0, 1.0)
    y = (np.asarray(CENTRES)[lane][:, None] + offset
         + np.where(changes[:, None], side[:, None] * WIDTH * (0.5 - 0.5 * np.cos(np.pi * ramp)),
                    0.0))
    t = (start[:, None] + k[None, :]) * 0.1
    x = x0[:, None] + speed[:, None] * k[None, :] * 0.1
    return pd.DataFrame({"track_id": np.repeat(np.arange(tracks), steps),
                         "t": np.round(t.reshape(-1), 1), "x": np.round(x.reshape(-1), 3),
                         "y": np.round(y.reshape(-1), 3)})


def run_replay_benchmark(tracks: int = 2000, seconds: float = 60.0,
                         out_dir: str | Path | None = None) -> pd.DataFrame:
    """Time the replay of ``tracks`` synthetic vehicles, with and without ``tracks.csv``.

    Returns:
        One row per case: vehicle-steps, seconds, vehicle-steps per second, the machine.
    """
    from behavior_id.cli import replay_file

    rows = []
    with tempfile.TemporaryDirectory() as folder:
        data, lanes = Path(folder) / "traffic.csv", Path(folder) / "lanes.csv"
        table = synthetic_traffic(tracks, seconds)
        table.to_csv(data, index=False)
        pd.DataFrame({"lane": range(len(CENTRES)), "centre": CENTRES,
                      "width": WIDTH}).to_csv(lanes, index=False)
        for with_tracks in (True, False):
            out = Path(folder) / ("all" if with_tracks else "summary")
            replay_file([data], "csv", lanes, 0.05, 0, None, out, False, tracks=with_tracks)
            start = time.perf_counter()
            replay_file([data], "csv", lanes, 0.05, 0, None, out, False, tracks=with_tracks)
            wall = time.perf_counter() - start
            rows.append({"case": "every table" if with_tracks else "without tracks.csv",
                         "vehicles": tracks, "vehicle_steps": len(table),
                         "seconds": wall, "vehicle_steps_per_s": len(table) / wall,
                         "cpu": cpu_model(), "cores": os.cpu_count()})
    result = pd.DataFrame(rows)
    if out_dir is not None:
        write_csv(result.round(4), Path(out_dir) / "replay_throughput.csv")
    return result
