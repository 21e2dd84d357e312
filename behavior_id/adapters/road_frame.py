"""highway-env positions in the ISO 8855 road frame, continuous per vehicle.

The road frame of a road segment (a highway-env edge) is that of its lane 0: ``x`` [m] along
the lane, ``y`` [m] its lateral offset **to the left**. highway-env's lateral axis points to the
right (its world y points down the screen), so ``y = -lateral``; this module is the only place
where that conversion is made.

When a vehicle moves onto another segment, both frames are evaluated at its position and the
difference is added to its later coordinates, so each vehicle's track stays continuous (a merge
lane, for example, keeps lane centres at integer multiples of the lane width in its frame).

On a two-way road (highway-env's ``two-way-v0``) the lanes driven the other way form the
reverse edge between the same two nodes. Of two such edges, the one whose start node comes
first in the network is the road's direction (:func:`road_edge`): vehicles on the other edge
are expressed in its frame, so oncoming traffic has ``vx < 0`` and every vehicle shares one
frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np

Edge = tuple[str, str]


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


class RoadFrame:
    """Per-vehicle road-frame coordinates on one highway-env road network.

    Args:
        network: The ``RoadNetwork`` of the environment's road.
    """

    def __init__(self, network: Any) -> None:
        self.network = network
        self._frames: dict[int, tuple[Edge, float, float]] = {}

    def local(self, edge: Edge, position: np.ndarray) -> tuple[float, float]:
        """Coordinates ``(x, y)`` [m] of a world position in the frame of ``edge``'s lane 0."""
        s, lateral = self.network.get_lane((edge[0], edge[1], 0)).local_coordinates(position)
        return float(s), -float(lateral)  # highway-env's lateral axis points right; ISO y left

    def coordinates(self, vehicle_id: int, vehicle: Any) -> tuple[float, float]:
        """Road-frame position of a vehicle, continuous across segments for that id."""
        edge = road_edge(self.network, vehicle.lane_index[:2])[0]
        s, y = self.local(edge, vehicle.position)
        previous = self._frames.get(vehicle_id)
        if previous is None:
            dx = dy = 0.0
        elif previous[0] != edge:
            s_old, y_old = self.local(previous[0], vehicle.position)
            dx, dy = s_old + previous[1] - s, y_old + previous[2] - y
        else:
            dx, dy = previous[1], previous[2]
        self._frames[vehicle_id] = (edge, dx, dy)
        return s + dx, y + dy

    def forget(self, keep: np.ndarray) -> None:
        """Drop the frames of every vehicle not in ``keep`` (ids ``(k,)``), gone for good."""
        keep_set = set(np.asarray(keep, dtype=np.int64).tolist())
        self._frames = {vid: f for vid, f in self._frames.items() if vid in keep_set}

    def __len__(self) -> int:
        """Number of vehicles with a kept frame."""
        return len(self._frames)

    def world(self, vehicle_id: int, x: float, y: float) -> tuple[float, float]:
        """highway-env world position of a road-frame point ``(x, y)`` [m] of a vehicle.

        The inverse of :meth:`coordinates`, in the frame the vehicle was last seen in (for an
        estimate of its position: its y is highway-env's, pointing right).

        Raises:
            KeyError: If the vehicle was never seen.
        """
        edge, dx, dy = self._frames[vehicle_id]
        lane = self.network.get_lane((edge[0], edge[1], 0))
        wx, wy = lane.position(x - dx, -(y - dy))  # ISO y left; highway-env lateral right
        return float(wx), float(wy)


def velocity(network: Any, vehicle: Any) -> tuple[float, float]:
    """Road-frame velocity ``(vx, vy)`` [m/s] of a vehicle.

    Along its segment's lane 0 (of the road's direction, :func:`road_edge`), and to the left:
    highway-env's lateral axis points right, so ``vy = -v sin(psi - h)`` for heading ``psi``
    and lane heading ``h``.
    """
    edge = road_edge(network, vehicle.lane_index[:2])[0]
    lane = network.get_lane((edge[0], edge[1], 0))
    s, _ = lane.local_coordinates(vehicle.position)
    delta = float(vehicle.heading) - float(lane.heading_at(s))
    speed = float(vehicle.speed)
    return speed * float(np.cos(delta)), -speed * float(np.sin(delta))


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


def direction(network: Any, vehicle: Any) -> int:
    """The direction of a vehicle's lane: +1 with the road, -1 for oncoming traffic.

    This is what the ego's map says: the prior for the sign of the vehicle's ``vx``.
    """
    return road_edge(network, vehicle.lane_index[:2])[1]
