"""Scripted actors: vehicles placed and maneuvered through highway-env's own API.

A scenario can place vehicles relative to the ego and force their maneuvers, to exercise every
risk label (``scenarios/cut_in_*.toml``, ``broken_down.toml``, ``parked_shoulder.toml``):

* ``cut_in``: a vehicle of the environment's ``other_vehicles_type`` (an ``IDMVehicle``, so
  the scenario's lane-change duration) without MOBIL, ``lane`` lanes beside the ego and
  ``ahead`` metres in front of it, that steers into the ego's lane at ``at`` seconds by setting
  its ``target_lane_index``;
* ``stopped``: the same class with target speed 0 in a travel lane (broken down);
* ``parked``: a plain ``Vehicle`` at rest on the shoulder, one lane width beyond the rightmost
  lane (outside every travel lane);
* ``oncoming``: on a two-way road (``two-way-v0``), the same class driving the other way in
  the oncoming lane ``lane`` lanes to the ego's left, ``ahead`` metres in front of it, that at
  ``at`` seconds crosses the divider into the ego's lane. Its target is an oncoming-direction
  lane over the ego's lane: the reverse of the ego's straight lane, added to the road network
  with ``RoadNetwork.add_lane`` when the road has none (``two-way-v0`` has not).

Lanes are counted in the ISO 8855 sense: ``lane = +1`` is the lane to the ego's left. highway-env
numbers its lanes from the left, so that is lane index ``k - 1``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from highway_env import utils
from highway_env.road.lane import LineType, StraightLane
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
        elif actor.kind == "oncoming":
            s_ego = ego.lane.local_coordinates(ego.position)[0]
            point = ego.lane.position(s_ego + actor.ahead, -actor.lane * ego.lane.width)
            index = _oncoming_lane(road.network, ego.lane_index, point)
            lane = road.network.get_lane((end, start, index))
            s_other = lane.local_coordinates(point)[0]
            vehicle = driver(road, lane.position(s_other, 0.0), lane.heading_at(s_other),
                             actor.speed, target_lane_index=(end, start, index),
                             target_speed=actor.speed, enable_lane_change=False)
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
        if actor.kind not in ("cut_in", "oncoming") or time < actor.at or getattr(
                vehicle, "_cut", False):
            continue
        if actor.kind == "cut_in":
            vehicle.target_lane_index = ego.lane_index
        else:  # across the divider, into the ego's lane but still driving the other way
            start, end, _ = ego.lane_index
            vehicle.target_lane_index = (end, start, _reverse_of(env.road.network,
                                                                 ego.lane_index))
        vehicle._cut = True


def _oncoming_lane(network: Any, ego_lane: tuple[str, str, int], point: np.ndarray) -> int:
    """Index of the lane of the reverse edge nearest to ``point`` (within half a lane width).

    Raises:
        ValueError: If the road has no lanes driven the other way there.
    """
    start, end, _ = ego_lane
    lanes = network.graph.get(end, {}).get(start, [])
    offsets = [abs(lane.local_coordinates(point)[1]) for lane in lanes]
    if not offsets or min(offsets) > 0.5 * lanes[int(np.argmin(offsets))].width:
        raise ValueError(f"an oncoming actor needs a lane driven the other way at {point!r}; "
                         f"the road {start!r} -> {end!r} has none there (use two-way-v0)")
    return int(np.argmin(offsets))


def _reverse_of(network: Any, lane_index: tuple[str, str, int]) -> int:
    """Index of the reverse-edge lane over the lane ``lane_index``, added if there is none."""
    start, end, _ = lane_index
    lane = network.get_lane(lane_index)
    for i, other in enumerate(network.graph.get(end, {}).get(start, [])):
        if np.allclose(other.start, lane.end) and np.allclose(other.end, lane.start):
            return i
    if not isinstance(lane, StraightLane):
        raise ValueError(f"an oncoming actor can cross only onto a straight lane; the ego's "
                         f"lane {lane_index!r} is a {type(lane).__name__}")
    network.add_lane(end, start, StraightLane(lane.end, lane.start, width=lane.width,
                                              line_types=(LineType.NONE, LineType.NONE)))
    return len(network.graph[end][start]) - 1
