"""Scripted actors: vehicles placed and maneuvered through highway-env's own API.

A scenario can place vehicles relative to the ego and force their maneuvers, to exercise every
risk label (``scenarios/cut_in_*.toml``, ``broken_down.toml``, ``parked_shoulder.toml``):

* ``cut_in``: a vehicle of the environment's ``other_vehicles_type`` (an ``IDMVehicle``, so
  the scenario's lane-change duration) without MOBIL, ``lane`` lanes beside the ego and
  ``ahead`` metres in front of it, that steers into the ego's lane at ``at`` seconds by setting
  its ``target_lane_index``;
* ``stopped``: the same class with target speed 0 in a travel lane (broken down);
* ``parked``: a plain ``Vehicle`` at rest on the shoulder, one lane width beyond the rightmost
  lane (outside every travel lane).

Lanes are counted in the ISO 8855 sense: ``lane = +1`` is the lane to the ego's left. highway-env
numbers its lanes from the left, so that is lane index ``k - 1``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from highway_env import utils
from highway_env.vehicle.kinematics import Vehicle


def place_actors(env: Any, actors: Sequence[Any]) -> list[Any]:
    """Add one highway-env vehicle per actor, relative to the ego; returns them in order.

    Args:
        env: The unwrapped environment, after reset.
        actors: Actor settings with ``kind``, ``lane``, ``ahead`` [m] and ``speed`` [m/s].

    Raises:
        ValueError: If an actor's lane does not exist on the ego's road.
    """
    road, ego = env.road, env.vehicle
    driver = utils.class_from_path(env.config["other_vehicles_type"])
    start, end, k = ego.lane_index
    lanes = len(road.network.graph[start][end])
    placed = []
    for actor in actors:
        s = ego.lane.local_coordinates(ego.position)[0] + actor.ahead
        if actor.kind == "parked":
            lane = road.network.get_lane((start, end, lanes - 1))
            vehicle = Vehicle(road, lane.position(s, lane.width), lane.heading_at(s), 0.0)
            vehicle.target_lane_index = vehicle.lane_index  # it does not drive: no target
        else:
            index = k - actor.lane
            if not 0 <= index < lanes:
                raise ValueError(f"actor lane {actor.lane!r} is off the road (the ego drives "
                                 f"in lane {k} of {lanes}, counted from the left)")
            lane = road.network.get_lane((start, end, index))
            speed = 0.0 if actor.kind == "stopped" else actor.speed
            vehicle = driver(road, lane.position(s, 0.0), lane.heading_at(s), speed,
                             target_lane_index=(start, end, index), target_speed=speed,
                             enable_lane_change=False)
        road.vehicles.append(vehicle)
        placed.append(vehicle)
    return placed


def trigger_actors(env: Any, actors: Sequence[Any], vehicles: Sequence[Any],
                   time: float) -> None:
    """Start the cut-ins whose time has come: their target lane becomes the ego's lane."""
    ego = env.vehicle
    for actor, vehicle in zip(actors, vehicles, strict=True):
        if actor.kind == "cut_in" and time >= actor.at and not getattr(vehicle, "_cut", False):
            vehicle.target_lane_index = ego.lane_index
            vehicle._cut = True
