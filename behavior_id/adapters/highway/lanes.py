"""The lane map of a highway-env road network, in the ISO 8855 world frame.

highway-env's world ``y`` points down the screen (to the right of ``x``); the ISO 8855 world
frame of the testbed is ``(x, -y)``. :func:`world_iso` makes that conversion, the only one for
highway-env positions, and :func:`lane_map` builds the road's
:class:`~behavior_id.core.roads.lane_map.LaneMap`:

* **the reference** is lane 0 of the road's main chain of edges: among the chains of
  consecutive edges driven in the road's direction (:func:`road_edge`), the one with the most
  lane-metres (the main road, not an on-ramp that joins it), so the road frame of a straight
  road is highway-env's own, ``(x, -y)``;
* **the lanes** are every lane of every edge, sampled every metre along its centre line (two
  points for a straight lane), projected into that frame, and joined end to end where one
  piece continues another; an on-ramp is then one lane that bends from its own course into
  the main road, with the slope and bend its centre line has there. Lanes driven the other way
  (two-way-v0) have ``direction = -1``. A lane ends (:attr:`Lane.start`, :attr:`Lane.end`)
  only where it begins or stops inside the reference's span.

On a two-way road the lanes driven the other way form the reverse edge between the same two
nodes. Of two such edges, the one whose start node comes first in the network is the road's
direction: vehicles on the other edge share its frame, so oncoming traffic has ``vx < 0``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from highway_env.road.lane import StraightLane

from behavior_id.core.roads.lane_map import Lane, LaneMap
from behavior_id.core.roads.reference_path import ReferencePath

Edge = tuple[str, str]
#: Spacing of the samples along a curved lane's centre line [m].
SAMPLE_SPACING = 1.0
#: Largest gap [m] between the end of one lane piece and the start of the next it continues.
JOIN_TOLERANCE = 0.5


def world_iso(position: np.ndarray) -> np.ndarray:
    """ISO 8855 world coordinates ``(..., 2)`` of highway-env world positions (``y`` flipped)."""
    position = np.asarray(position, dtype=np.float64)
    return np.stack([position[..., 0], -position[..., 1]], axis=-1)


def road_edge(network: Any, edge: Edge) -> tuple[Edge, int]:
    """The edge whose frame ``edge``'s vehicles use, and their direction along it (+1 or -1).

    ``edge`` itself (+1), unless the reverse edge exists and its start node comes first in the
    network (-1: ``edge`` carries oncoming traffic).
    """
    start, end = edge
    graph = network.graph
    if start in graph.get(end, {}):
        nodes = list(graph)
        if nodes.index(end) < nodes.index(start):
            return (end, start), -1
    return edge, 1


def direction(network: Any, vehicle: Any) -> int:
    """+1 where a vehicle's lane runs in the road's direction, -1 for oncoming traffic."""
    return road_edge(network, vehicle.lane_index[:2])[1]


def _centre_line(lane: Any) -> np.ndarray:
    """ISO world points ``(k, 2)`` of a highway-env lane's centre line, in its direction."""
    if isinstance(lane, StraightLane) and type(lane) is StraightLane:
        longitudinal = np.array([0.0, float(lane.length)])
    else:
        count = max(2, int(np.ceil(float(lane.length) / SAMPLE_SPACING)) + 1)
        longitudinal = np.linspace(0.0, float(lane.length), count)
    return world_iso(np.array([lane.position(s, 0.0) for s in longitudinal]))


def _main_chain(network: Any) -> list[Edge]:
    """The chain of road-direction edges with the most lane-metres."""
    edges = [(a, b) for a, ends in network.graph.items() for b in ends
             if road_edge(network, (a, b))[1] == 1]
    weight = {e: len(network.graph[e[0]][e[1]]) * float(network.graph[e[0]][e[1]][0].length)
              for e in edges}
    best: tuple[float, list[Edge]] = (-1.0, [])

    def walk(chain: list[Edge], total: float) -> None:
        nonlocal best
        nexts = [e for e in edges if e[0] == chain[-1][1] and e not in chain]
        if not nexts and total > best[0]:
            best = (total, list(chain))
        for e in nexts:
            walk([*chain, e], total + weight[e])

    heads = [e for e in edges if not any(f[1] == e[0] for f in edges)] or edges[:1]
    for e in heads:
        walk([e], weight[e])
    return best[1]


def lane_map(network: Any, name: str = "highway-env") -> LaneMap:
    """The lane map of a highway-env ``RoadNetwork`` (see the module docstring)."""
    chain = _main_chain(network)
    points = np.concatenate([_centre_line(network.graph[a][b][0]) for a, b in chain])
    reference = ReferencePath(points)
    pieces = []  # (s, d, width, direction) of every lane of every edge
    for a, ends in network.graph.items():
        for b, lanes in ends.items():
            sign = road_edge(network, (a, b))[1]
            for lane in lanes:
                s, d = reference.project(_centre_line(lane))
                order = np.argsort(s, kind="stable")
                pieces.append((s[order], d[order], float(lane.width), sign))
    lanes = []
    used = [False] * len(pieces)
    first_s, last_s = 0.0, reference.total_length
    for i in sorted(range(len(pieces)), key=lambda k: pieces[k][0][0]):
        if used[i]:
            continue
        used[i] = True
        s, d, width, sign = pieces[i]
        parts_s, parts_d = [s], [d]
        while True:  # append the piece that continues this one
            tail_s, tail_d = parts_s[-1][-1], parts_d[-1][-1]
            follow = [k for k in range(len(pieces)) if not used[k]
                      and pieces[k][3] == sign and abs(pieces[k][0][0] - tail_s) <= JOIN_TOLERANCE
                      and abs(pieces[k][1][0] - tail_d) <= JOIN_TOLERANCE]
            if not follow:
                break
            k = follow[0]
            used[k] = True
            parts_s.append(pieces[k][0][1:])
            parts_d.append(pieces[k][1][1:])
        s_all, d_all = np.concatenate(parts_s), np.concatenate(parts_d)
        keep = np.concatenate([[True], np.diff(s_all) > 1e-9])
        s_all, d_all = s_all[keep], d_all[keep]
        start = -np.inf if s_all[0] <= first_s + JOIN_TOLERANCE else float(s_all[0])
        end = np.inf if s_all[-1] >= last_s - JOIN_TOLERANCE else float(s_all[-1])
        if np.ptp(d_all) == 0.0:  # parallel to the reference: one station says it all
            s_all, d_all = s_all[:1], d_all[:1]
        lane_id = len(lanes)
        lanes.append(Lane(lane_id, s_all, d_all, np.full(len(s_all), width), sign, start, end))
    return LaneMap(reference, lanes, name)


def lane_truth(network: Any, vehicle: Any) -> tuple[int, int, int, float]:
    """A vehicle's lane truth: ``(lane, target, side, target_offset)``.

    ``side`` is +1 when the target lane lies to the left (ISO +y of the road frame), -1 to the
    right, 0 when the target is the current lane or on another segment; ``target_offset`` is the
    vehicle's lateral offset from the target lane's centre [m], positive to the left. ``lane``
    and ``target`` are highway-env's lane numbers on the vehicle's own edge.
    """
    lane_index, target_index = vehicle.lane_index, vehicle.target_lane_index
    target_lane = network.get_lane(target_index)
    lateral_target = float(target_lane.local_coordinates(vehicle.position)[1])
    side = 0
    if target_index[:2] == lane_index[:2] and target_index[2] != lane_index[2]:
        lateral_current = float(network.get_lane(lane_index).local_coordinates(
            vehicle.position)[1])
        # the vehicle sits right of a target on its left, so its lateral (pointing right)
        # from the target's centre exceeds the one from its own lane's centre
        side = 1 if lateral_target - lateral_current > 0 else -1
    # an oncoming vehicle's lanes point the other way: its left is the road frame's right
    sign = road_edge(network, lane_index[:2])[1]
    return int(lane_index[2]), int(target_index[2]), sign * side, -sign * lateral_target


def ego_velocity(lanes: LaneMap, vehicle: Any) -> tuple[float, float]:
    """Road-frame velocity ``(vx, vy)`` [m/s] of a highway-env vehicle.

    Along the reference at its station, and to the left: highway-env's headings turn towards
    its y (right), so ``vy = -v sin(psi - h)`` for heading ``psi`` and reference heading ``h``
    (both highway-env's).
    """
    s = lanes.to_road(world_iso(vehicle.position)[None])[0, 0]
    delta = float(vehicle.heading) - float(-lanes.reference.heading(s))
    speed = float(vehicle.speed)
    return speed * float(np.cos(delta)), -speed * float(np.sin(delta))
