"""Simulated traffic for the scenario runs: one recorded episode per seed and setting.

The recording holds what the ego's sensor saw (true road-frame and world positions, the
simulator's lane truth) and the ego itself, with the road's lane map; every noise level and
bank variant is then run on it (:mod:`.identification`).
"""

from __future__ import annotations

from typing import NamedTuple

import pandas as pd
from tqdm import tqdm

from behavior_id.config.loading import ConfigError
from behavior_id.config.scenario import LaneChangeSetting, Scenario
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.truth.lane_change_events import lane_change_events

#: Seeds of the calibration episodes start here, apart from the evaluation seeds.
CALIBRATION_SEED0 = 100_000


class Episode(NamedTuple):
    """One recorded episode.

    Attributes:
        seed: Its seed.
        rows: What the sensor saw, one row per step and vehicle in range (``step``,
            ``vehicle``, ``x``, ``y``, ``world_x``, ``world_y``, ``direction`` and the lane
            truth, sorted by vehicle and step).
        ego: The ego's own rows, one per step (``None`` in SUMO traffic, which has no ego).
        lanes: The road's lane map.
    """

    seed: int
    rows: pd.DataFrame
    ego: pd.DataFrame | None
    lanes: LaneMap


def record(scenario: Scenario, setting: LaneChangeSetting, seeds: list[int],
           progress: bool) -> list[Episode]:
    """Simulate and record one episode per seed, with highway-env or SUMO."""
    if scenario.simulator == "sumo":
        return _record_sumo(scenario, setting, seeds, progress)
    from behavior_id.adapters.highway.traffic_recording import (
        env_settings,
        make_env,
        record_episode,
    )

    try:
        env = make_env(scenario.env, scenario.env_config, env_settings(scenario, setting))
    except ValueError as error:
        raise ConfigError(f"scenario {scenario.scenario!r}: {error}") from error
    out = []
    for seed in tqdm(seeds, desc=f"{scenario.scenario}/{setting.name} simulate", unit="episode",
                     disable=not progress):
        seen, own, lanes = record_episode(env, seed, scenario.steps, scenario.sensor_range,
                                          scenario.actors, ego_drives=scenario.ego == "idm")
        rows = pd.DataFrame(seen).sort_values(["vehicle", "step"], kind="stable")
        out.append(Episode(seed, rows, pd.DataFrame(own), lanes))
    env.close()
    return out


def _record_sumo(scenario: Scenario, setting: LaneChangeSetting, seeds: list[int],
                 progress: bool) -> list[Episode]:
    """SUMO episodes (:mod:`behavior_id.adapters.sumo.traffic`): the road is built anew."""
    from behavior_id.adapters.sumo.traffic import record_episode

    out = []
    for seed in tqdm(seeds, desc=f"{scenario.scenario}/{setting.name} simulate", unit="episode",
                     disable=not progress):
        try:
            seen, _, lanes = record_episode(scenario, setting, seed)
        except ValueError as error:
            raise ConfigError(f"scenario {scenario.scenario!r}: {error}") from error
        rows = pd.DataFrame(seen).sort_values(["vehicle", "step"], kind="stable")
        out.append(Episode(seed, rows, None, lanes))
    return out


def events_of(rows: pd.DataFrame, lane_width: float, warmup_steps: int) -> pd.DataFrame:
    """Lane-change events of one recorded episode (see :mod:`.lane_change_events`)."""
    found = lane_change_events(*(rows[c].to_numpy() for c in
                                 ("vehicle", "step", "lane", "target", "side", "target_offset")),
                               lane_width, warmup=warmup_steps)
    return pd.DataFrame(found)


