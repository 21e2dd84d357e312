"""Benchmark: SUMO as a live traffic source, alone and with the testbed's observer.

For each vehicle count ``N`` and lane-change model, one SUMO run (libsumo, in this process)
on the traffic of ``scenarios/sumo_*.toml`` (4 lanes of 3.5 m, 33.33 m/s, 3000 veh/h, 10 Hz)
on a straight road long enough to hold ``N`` vehicles at that flow's density:

    L = N v / q,      v = the speed limit,  q = the flow [veh/s],

so that ``N`` vehicles placed along the road at the start (spread over its edges, each at a
random free position) and the inflow ``q`` keep about ``N`` on it: a vehicle drives at its
own multiple of the speed limit (mean 1), so the density ``q / v`` of the inflow is that of
the start. The count measured in the timed window is in the table (``vehicles_mean``,
``_min``, ``_max``). After :data:`WARMUP_S` simulated seconds (the traffic mixes, the bank's
kernels compile), ``seconds`` are timed step by step, on the same traffic:

* **SUMO alone**: ``simulationStep`` and reading every vehicle's position from its
  subscription (what any consumer needs);
* **the observer**: every vehicle's world position into the road frame
  (``LaneMap.to_road``), then :meth:`TrafficIdentifier.step` with the main ``lane_target``
  bank and 5 cm white noise, every vehicle on the road being in view (as
  :mod:`behavior_id.benchmarks.observer` does for highway-env).

Each row reports both as a ratio to real time (simulated seconds / wall seconds), with the
machine's CPU model and core count.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.runtime.atomic_io import write_csv

#: Simulated seconds before the timing starts.
WARMUP_S = 30.0
#: Step length [s] (10 Hz, as the scenarios).
DT = 0.1
#: The traffic of ``scenarios/sumo_*.toml``.
LANES, LANE_WIDTH, SPEED_LIMIT, FLOW = 4, 3.5, 33.33, 3000.0


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; else what :mod:`platform` says)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def road_length(vehicles: int) -> float:
    """Length [m] of the road that holds ``vehicles`` at the flow's density, ``N v / q``."""
    return vehicles * SPEED_LIMIT / (FLOW / 3600.0)


def _one(vehicles: int, model: str, seconds: float, seed: int) -> dict:
    """Time one run (see the module docstring)."""
    import libsumo
    import traci.constants as tc

    from behavior_id.adapters.sumo.traffic import VehicleReader, running
    from behavior_id.config.scenario import LaneChangeSetting, SumoRoad
    from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig
    from behavior_id.core.tracking.measurement_noise import MeasurementNoise, NoiseModel
    from behavior_id.core.tracking.traffic_identifier import TrafficIdentifier

    length = road_length(vehicles)
    road = SumoRoad(points=((0.0, 0.0), (length, 0.0)), lanes=LANES, lane_width=LANE_WIDTH,
                    speed_limit=SPEED_LIMIT, flow=FLOW, warmup=WARMUP_S, observe_from=0.0,
                    observe_to=length)
    setting = LaneChangeSetting(model.lower(), model=model)
    warmup_steps, steps = round(WARMUP_S / DT), round(seconds / DT)
    with running(road, setting, DT, seed, WARMUP_S + seconds + 1.0, prefill=vehicles) as run:
        lanes = run.lanes
        identifier = TrafficIdentifier(ManeuverBankConfig(), lanes, DT, LaneChangeShape(),
                                       MeasurementNoise(NoiseModel(0.05),
                                                        np.random.default_rng(seed)),
                                       variants=("lane_target",))
        reader = VehicleReader((tc.VAR_POSITION,))
        sumo_s = observer_s = 0.0
        counts = []
        for k in range(warmup_steps + steps):
            start = time.perf_counter()
            libsumo.simulationStep()
            _, ids, results = reader.results()
            world = np.array([r[tc.VAR_POSITION] for r in results],
                             dtype=np.float64).reshape(len(ids), 2)
            mid = time.perf_counter()
            identifier.step(ids, lanes.to_road(world), np.ones(len(ids), dtype=np.int64))
            stop = time.perf_counter()
            if k >= warmup_steps:
                sumo_s += mid - start
                observer_s += stop - mid
                counts.append(len(ids))
        edges = len(run.network.edges)
    simulated = steps * DT
    return {"model": model, "vehicles": vehicles, "vehicles_mean": float(np.mean(counts)),
            "vehicles_min": int(np.min(counts)), "vehicles_max": int(np.max(counts)),
            "road_m": length, "edges": edges, "simulated_s": simulated, "steps": steps,
            "sumo_wall_s": sumo_s, "observed_wall_s": sumo_s + observer_s,
            "sumo_x_real_time": simulated / sumo_s,
            "observed_x_real_time": simulated / (sumo_s + observer_s),
            "sumo_ms_per_step": 1e3 * sumo_s / steps,
            "observer_ms_per_step": 1e3 * observer_s / steps,
            "cpu": cpu_model(), "cores": os.cpu_count()}


def run_sumo_benchmark(vehicle_counts: Sequence[int] = (100, 1000), seconds: float = 60.0,
                       out_dir: str | Path | None = None, *,
                       models: Sequence[str] = ("SL2015", "LC2013"), seed: int = 0
                       ) -> pd.DataFrame:
    """Time SUMO alone and SUMO with the observer, per vehicle count and lane-change model.

    Args:
        vehicle_counts: Vehicles on the road (each sets the road's length).
        seconds: Simulated seconds timed per run, after :data:`WARMUP_S`.
        out_dir: Folder for ``sumo_benchmark.csv`` (``None``: write nothing).
        models: SUMO lane-change models (``SL2015``, ``LC2013``).
        seed: SUMO's seed and the noise's.

    Returns:
        One row per count and model: ``model``, ``vehicles``, ``vehicles_mean``/``_min``/
        ``_max`` (measured), ``road_m``, ``edges``, ``simulated_s``, ``steps``,
        ``sumo_wall_s``, ``observed_wall_s`` (SUMO and the observer), ``sumo_x_real_time``,
        ``observed_x_real_time`` (simulated / wall seconds), ``sumo_ms_per_step``,
        ``observer_ms_per_step``, ``cpu`` and ``cores``.

    Raises:
        ValueError: On a count below 1, ``seconds <= 0`` or an unknown model.
    """
    if not seconds > 0:
        raise ValueError(f"seconds must be > 0; got {seconds!r}")
    for count in vehicle_counts:
        if int(count) != count or count < 1:
            raise ValueError(f"vehicle counts must be integers >= 1; got {count!r}")
    for model in models:
        if model not in ("SL2015", "LC2013"):
            raise ValueError(f"models must be SL2015 or LC2013; got {model!r}")
    table = pd.DataFrame([_one(int(count), model, float(seconds), seed)
                          for count in vehicle_counts for model in models])
    if out_dir is not None:
        write_csv(table, Path(out_dir) / "sumo_benchmark.csv")
    return table
