"""Endless highway traffic for long runs: vehicles keep entering and leaving the sensor's range.

highway-env's ``highway-v0`` builds a 10 km road and places all its vehicles at the reset, so
after a few minutes the ego runs off the road's end and its neighbours stay the same.
:func:`make_endless` gives the environment a road long enough for ``minutes`` of driving at
the speed limit, and :func:`renew_traffic` (called every simulated second) tows away every
vehicle more than ``reach`` from the ego, or crashed, and spawns new IDM/MOBIL vehicles, in
random lanes just outside the sensor's range ahead of or behind the ego, to keep the count.
"""

from __future__ import annotations

import types
from typing import Any

import gymnasium as gym
import numpy as np
from highway_env import utils
from highway_env.road.road import Road, RoadNetwork

#: Speed limit of the endless road [m/s] (highway-v0's).
SPEED_LIMIT = 30.0
#: Least gap to another vehicle in the lane where a new vehicle is spawned [m].
SPAWN_GAP = 30.0


def make_endless(env: gym.Env, minutes: float) -> None:
    """Make ``env`` (a highway-v0 environment) build a road for ``minutes`` at the next reset.

    Args:
        env: The environment, before its reset.
        minutes: Simulated minutes the road must last at the speed limit.

    Raises:
        ValueError: If ``env`` is not highway-env's highway environment or ``minutes`` <= 0.
    """
    highway = env.unwrapped
    if not hasattr(highway, "_create_road") or "lanes_count" not in highway.config:
        raise ValueError(f"env must be highway-env's highway environment; got {highway!r}")
    if not minutes > 0:
        raise ValueError(f"minutes must be > 0; got {minutes!r}")
    length = 60.0 * minutes * SPEED_LIMIT + 2_000.0

    def create_road(self: Any) -> None:
        self.road = Road(network=RoadNetwork.straight_road_network(
            self.config["lanes_count"], length=length, speed_limit=SPEED_LIMIT),
            np_random=self.np_random, record_history=self.config["show_trajectories"])

    highway._create_road = types.MethodType(create_road, highway)


def renew_traffic(env: gym.Env, count: int, sensor_range: float, reach: float,
                  rng: np.random.Generator) -> tuple[int, int]:
    """Tow away far or crashed vehicles and spawn new ones outside the sensor's range.

    Args:
        env: The environment (after its reset).
        count: Vehicles to keep on the road besides the ego.
        sensor_range: The ego's sensor range [m]; new vehicles appear 10-60 m beyond it.
        reach: Vehicles farther than this from the ego [m] are removed (> sensor range).
        rng: Generator of the new vehicles' lanes, places and speeds.

    Returns:
        The numbers of vehicles removed and spawned.
    """
    highway = env.unwrapped
    road, ego = highway.road, highway.vehicle
    ex = float(ego.position[0])
    before = len(road.vehicles)
    road.vehicles = [v for v in road.vehicles if v is ego
                     or (abs(float(v.position[0]) - ex) <= reach and not v.crashed)]
    removed = before - len(road.vehicles)
    vehicle_class = utils.class_from_path(highway.config["other_vehicles_type"])
    lanes = highway.config["lanes_count"]
    spawned = 0
    for _ in range(4 * count):  # a few tries per missing vehicle; a crowded road gets fewer
        if len(road.vehicles) - 1 >= count:
            break
        lane = int(rng.integers(lanes))
        side = 1.0 if rng.random() < 0.5 else -1.0
        x = ex + side * (sensor_range + rng.uniform(10.0, 60.0))
        if x < 0 or any(v.lane_index[2] == lane and abs(float(v.position[0]) - x) < SPAWN_GAP
                        for v in road.vehicles):
            continue
        # ahead slower, behind faster: both come into the sensor's range
        speed = float(rng.uniform(18.0, 24.0) if side > 0 else rng.uniform(26.0, 30.0))
        vehicle = vehicle_class.make_on_lane(road, ("0", "1", lane), x, speed=speed)
        vehicle.randomize_behavior()
        road.vehicles.append(vehicle)
        spawned += 1
    return removed, spawned
