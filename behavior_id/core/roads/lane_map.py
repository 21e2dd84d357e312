"""A road's lanes in its curvilinear road frame: centre lines, widths, neighbours.

A :class:`LaneMap` is one road: a :class:`~behavior_id.core.roads.reference_path.ReferencePath`
whose coordinates ``(s, d)`` are the road frame of every vehicle on it (ISO 8855: ``x = s``
along the road in the direction of travel, ``y = d`` to the left), and its lanes. Each
:class:`Lane` gives its centre ``c(s)`` [m] and width ``w(s)`` [m] at stations ``s`` [m] of the
reference, linear in between, over the stretch ``s_0 .. s_end`` where it exists. A lane parallel
to the reference has a constant ``c``; one that bends away from it (an on-ramp, a lane whose
centre wanders in a recorded map) is resampled on stations :data:`STATION_SPACING` apart and
has the slope ``c'(s)`` and the bend ``c''(s)``, by central differences on them, which the
lane-keeping models follow: a vehicle that holds the
lane's centre moves laterally at ``vy = c'(s) vx`` with ``dvy/dt = c''(s) vx^2``.

**Slots.** The lane rule (:mod:`behavior_id.core.tracking.lane_reference`) keeps each track in a
*slot* ``(lane, shift)``: a lane of the map (``shift = 0``), or a virtual lane ``shift`` widths
beyond an edge lane (a shoulder, or the space left of the leftmost lane), centred at ``c(s) + shift
w(s)``. Beside a slot, its left neighbour is the lane whose centre at ``s`` lies nearest to the left
(more than half a width away), or the next virtual slot; the right one likewise. Slots let a parked
car on the shoulder keep lane-keeping there, and a lane change towards a missing lane be modelled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from behavior_id.core.argument_checks import finite, float_array, show
from behavior_id.core.roads.reference_path import ReferencePath

#: Spacing [m] of the uniform stations on which a lane that is not parallel to the reference
#: keeps its centre and width (its slope and bend are central differences on them).
STATION_SPACING = 1.0


@dataclass(frozen=True, eq=False)
class Lane:
    """One lane of a :class:`LaneMap`.

    Attributes:
        lane_id: The source's lane number (highway-env's lane index, SUMO's lane index,
            a CommonRoad lanelet chain's first id, a recording's lane column).
        s: Stations ``(k,)`` [m] along the reference, increasing; ``k = 1`` for a lane that
            is the same everywhere.
        centre: Centre ``d`` [m] at the stations ``(k,)``.
        width: Width [m] at the stations ``(k,)``, > 0.
        direction: +1 for traffic in the reference's direction, -1 for oncoming lanes.
        start, end: Where the lane exists along the reference [m]; ``-inf`` / ``inf`` for a
            lane without ends. Outside, its centre and width keep their end values.
    """

    lane_id: int
    s: np.ndarray
    centre: np.ndarray
    width: np.ndarray
    direction: int = 1
    start: float = -np.inf
    end: float = np.inf

    def __post_init__(self) -> None:
        s = finite("s", float_array("s", self.s, [(-1,)]))
        centre = finite("centre", float_array("centre", self.centre, [s.shape]))
        width = finite("width", float_array("width", self.width, [s.shape]))
        if len(s) == 0 or np.any(np.diff(s) <= 0):
            raise ValueError(f"lane {self.lane_id}: s must be non-empty and increasing; got "
                             f"{show(s)}")
        if np.any(width <= 0):
            raise ValueError(f"lane {self.lane_id}: width must be > 0; got {show(width)}")
        if self.direction not in (1, -1):
            raise ValueError(f"lane {self.lane_id}: direction must be +1 or -1; got "
                             f"{self.direction!r}")
        if not self.start < self.end:
            raise ValueError(f"lane {self.lane_id}: start must be < end; got {self.start!r}, "
                             f"{self.end!r}")
        if len(s) > 1 and not (np.all(centre == centre[0]) and np.all(width == width[0])):
            # a uniform grid, so that the derivatives and the interpolation stay local
            count = int(np.ceil((s[-1] - s[0]) / STATION_SPACING)) + 1
            grid = np.linspace(s[0], s[-1], max(count, 2))
            centre, width = np.interp(grid, s, centre), np.interp(grid, s, width)
            s = grid
        slope = np.gradient(centre, s) if len(s) > 2 else np.zeros_like(s) + (
            (centre[-1] - centre[0]) / (s[-1] - s[0]) if len(s) == 2 else 0.0)
        bend = np.gradient(slope, s) if len(s) > 2 else np.zeros_like(s)
        for name, value in (("s", s), ("centre", centre), ("width", width), ("slope", slope),
                            ("bend", bend)):
            value = np.array(value, dtype=np.float64)
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    @property
    def constant(self) -> bool:
        """Whether centre and width are the same everywhere (a lane parallel to the reference)."""
        return bool(np.all(self.centre == self.centre[0]) and np.all(self.width == self.width[0]))

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Centre, width, slope ``c'`` [-] and bend ``c''`` [1/m] at stations ``s``."""
        s = np.asarray(s, dtype=np.float64)
        if len(self.s) == 1 or self.constant:
            ones = np.ones_like(s)
            return (self.centre[0] * ones, self.width[0] * ones, np.zeros_like(s),
                    np.zeros_like(s))
        return (np.interp(s, self.s, self.centre), np.interp(s, self.s, self.width),
                np.interp(s, self.s, self.slope), np.interp(s, self.s, self.bend))

    def covers(self, s: np.ndarray) -> np.ndarray:
        """Whether the lane exists at stations ``s``."""
        s = np.asarray(s, dtype=np.float64)
        return (s >= self.start) & (s <= self.end)


@dataclass(frozen=True)
class SlotGeometry:
    """Geometry of one slot per track at its station (arrays ``(n,)``)."""

    centre: np.ndarray
    width: np.ndarray
    slope: np.ndarray
    bend: np.ndarray


# -- compiled queries -------------------------------------------------------------------------
# The lane rule asks these of every track at every step; one compiled pass over tracks x lanes
# replaced a NumPy call per lane, which cost most of a replay's step. The lanes' stations and
# values are concatenated, lane j owning entries offsets[j] .. offsets[j + 1] - 1.


@njit(cache=True)
def _lane_at(j, s, offsets, stations, values, out):
    """Lane ``j``'s centre, width, slope and bend at station ``s`` into ``out`` (4,).

    Linear between its stations, its end values beyond them (as ``numpy.interp``).
    """
    lo, hi = offsets[j], offsets[j + 1] - 1
    if hi == lo or s <= stations[lo]:
        k, f = lo, 0.0
    elif s >= stations[hi]:
        k, f = hi, 0.0
    else:
        a, b = lo, hi  # stations[a] <= s < stations[b]
        while b - a > 1:
            mid = (a + b) // 2
            if stations[mid] <= s:
                a = mid
            else:
                b = mid
        k, f = a, (s - stations[a]) / (stations[a + 1] - stations[a])
    for q in range(4):
        v = values[q, k]
        out[q] = v if f == 0.0 else v + f * (values[q, k + 1] - v)


@njit(cache=True)
def _lanes_at(s, offsets, stations, values, start, end, bounded, centre, width, covers):
    """Every lane's centre, width and existence at each station: (n, L) each."""
    lanes = len(start)
    out = np.empty(4)
    for i in range(len(s)):
        for j in range(lanes):
            _lane_at(j, s[i], offsets, stations, values, out)
            centre[i, j], width[i, j] = out[0], out[1]
            covers[i, j] = (not bounded) or (start[j] <= s[i] <= end[j])


@njit(cache=True)
def _nearest_kernel(s, d, offsets, stations, values, start, end, bounded, row, shift):
    """The nearest slot of each position (see :meth:`LaneMap.nearest_slot`)."""
    lanes = len(start)
    c = np.empty(lanes)
    w = np.empty(lanes)
    cov = np.empty(lanes, dtype=np.bool_)
    out = np.empty(4)
    for i in range(len(s)):
        any_cov = False
        for j in range(lanes):
            _lane_at(j, s[i], offsets, stations, values, out)
            c[j], w[j] = out[0], out[1]
            cov[j] = (not bounded) or (start[j] <= s[i] <= end[j])
            any_cov = any_cov or cov[j]
        best, gap = 0, np.inf
        for j in range(lanes):
            if (cov[j] or not any_cov) and abs(d[i] - c[j]) < gap:
                best, gap = j, abs(d[i] - c[j])
        cb, wb = c[best], w[best]
        beyond_left, beyond_right = True, True
        for j in range(lanes):
            if cov[j] or not any_cov:
                if c[j] > cb + 0.5 * wb:
                    beyond_left = False
                if c[j] < cb - 0.5 * wb:
                    beyond_right = False
        k = np.rint((d[i] - cb) / wb)
        row[i] = best
        shift[i] = int(k) if (k > 0 and beyond_left) or (k < 0 and beyond_right) else 0


@njit(cache=True)
def _geometry_kernel(s, row, shift, offsets, stations, values, centre, width, slope, bend):
    """Centre, width, slope and bend of each slot at its station."""
    out = np.empty(4)
    for i in range(len(s)):
        _lane_at(row[i], s[i], offsets, stations, values, out)
        centre[i] = out[0] + shift[i] * out[1]
        width[i], slope[i], bend[i] = out[1], out[2], out[3]


@njit(cache=True)
def _neighbour_kernel(s, row, shift, side, offsets, stations, values, start, end, bounded,
                      new_row, new_shift):
    """The slot beside each slot on ``side`` (see :meth:`LaneMap.neighbour_slot`)."""
    lanes = len(start)
    out = np.empty(4)
    for i in range(len(s)):
        _lane_at(row[i], s[i], offsets, stations, values, out)
        c, w = out[0], out[1]
        best, gap = -1, np.inf
        for j in range(lanes):
            if bounded and not (start[j] <= s[i] <= end[j]):
                continue
            _lane_at(j, s[i], offsets, stations, values, out)
            ahead = side * (out[0] - c)
            if ahead > 0.5 * w and ahead < gap:
                best, gap = j, ahead
        if best >= 0 and shift[i] == 0:
            new_row[i], new_shift[i] = best, 0
        else:  # back towards the road from a virtual slot, or further out
            new_row[i], new_shift[i] = row[i], shift[i] + side


class LaneMap:
    """A road: its reference path and its lanes (see the module docstring).

    Args:
        reference: The reference path; its ``(s, d)`` is the road frame.
        lanes: The lanes, any order.
        name: What the map is, for messages.

    Raises:
        ValueError: Without lanes, or with repeated lane ids.
    """

    def __init__(self, reference: ReferencePath, lanes: Sequence[Lane], name: str = "") -> None:
        lanes = tuple(lanes)
        if not lanes:
            raise ValueError(f"lane map {name!r} needs at least one lane")
        ids = [lane.lane_id for lane in lanes]
        if len(set(ids)) != len(ids):
            raise ValueError(f"lane map {name!r}: lane ids repeat: {ids}")
        self.reference = reference
        self.lanes = lanes
        self.name = name
        self.lane_ids = np.array(ids, dtype=np.int64)
        self._row = {lane_id: i for i, lane_id in enumerate(ids)}
        self._bounded = any(np.isfinite(lane.start) or np.isfinite(lane.end) for lane in lanes)
        counts = [1 if lane.constant else len(lane.s) for lane in lanes]
        self._offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._stations = np.concatenate([lane.s[:k] for lane, k in zip(lanes, counts,
                                                                       strict=True)])
        self._values = np.ascontiguousarray(np.concatenate(
            [np.stack([lane.centre[:k], lane.width[:k],
                       lane.slope[:k] if k > 1 else np.zeros(1),
                       lane.bend[:k] if k > 1 else np.zeros(1)])
             for lane, k in zip(lanes, counts, strict=True)], axis=1))
        self._start = np.array([lane.start for lane in lanes], dtype=np.float64)
        self._end = np.array([lane.end for lane in lanes], dtype=np.float64)

    @classmethod
    def straight(cls, centres: Sequence[float], widths: Sequence[float] | float,
                 lane_ids: Sequence[int] | None = None, *, length: float = 1e5,
                 name: str = "") -> LaneMap:
        """Parallel lanes along a straight reference from the origin along +x.

        The road frame is the world frame (``s = x``, ``d = y``) from ``x = 0`` to ``length``
        [m] (and, extended, beyond).

        Args:
            centres: Lane centres [m].
            widths: Lane widths [m], one for all or one per lane.
            lane_ids: The lanes' ids (default ``0 .. len(centres) - 1``).
            length: Length of the reference [m].
            name: What the map is.
        """
        centres = np.asarray(centres, dtype=np.float64).reshape(-1)
        widths = np.broadcast_to(np.asarray(widths, dtype=np.float64), centres.shape)
        ids = range(len(centres)) if lane_ids is None else lane_ids
        reference = ReferencePath(np.array([[0.0, 0.0], [float(length), 0.0]]))
        lanes = [Lane(int(i), np.zeros(1), np.array([c]), np.array([w]))
                 for i, c, w in zip(ids, centres, widths, strict=True)]
        return cls(reference, lanes, name)

    @property
    def parallel(self) -> bool:
        """Whether every lane is parallel to the reference (its centre and width constant)."""
        return all(lane.constant for lane in self.lanes)

    @property
    def typical_width(self) -> float:
        """The median lane width [m] over every lane's stations."""
        return float(np.median(np.concatenate([lane.width for lane in self.lanes])))

    # -- frames ---------------------------------------------------------------------------------

    def to_road(self, world_xy: np.ndarray) -> np.ndarray:
        """Road-frame positions ``(n, 2)`` ``(s, d)`` [m] of world positions ``(n, 2)``."""
        s, d = self.reference.project(world_xy)
        return np.column_stack([s, d])

    def to_world(self, road_xy: np.ndarray) -> np.ndarray:
        """World positions ``(n, 2)`` of road-frame positions ``(n, 2)``."""
        road_xy = np.asarray(road_xy, dtype=np.float64).reshape(-1, 2)
        return self.reference.point(road_xy[:, 0], road_xy[:, 1])

    # -- lanes ----------------------------------------------------------------------------------

    def row_of(self, lane_id: int) -> int:
        """Index in :attr:`lanes` of the lane with this id.

        Raises:
            KeyError: If the map has no such lane.
        """
        return self._row[int(lane_id)]

    def centres_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every lane's centre and width at stations ``s`` ``(n,)``: ``(n, L)`` each.

        Also returns ``covers`` ``(n, L)``: whether the lane exists there.
        """
        s = np.ascontiguousarray(s, dtype=np.float64).reshape(-1)
        n, count = len(s), len(self.lanes)
        centre, width = np.empty((n, count)), np.empty((n, count))
        covers = np.empty((n, count), dtype=bool)
        _lanes_at(s, self._offsets, self._stations, self._values, self._start, self._end,
                  self._bounded, centre, width, covers)
        return centre, width, covers

    def travel_centres(self, s: float) -> np.ndarray:
        """The distinct centres [m] of the lanes that exist at station ``s``, left to right."""
        centre, _, covers = self.centres_at(np.array([float(s)]))
        return np.unique(centre[0][covers[0]])[::-1].copy()

    def nearest_slot(self, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The slot ``(lane row, shift)`` nearest to each road-frame position.

        The nearest lane among those that exist at ``s`` (all lanes where none does); beyond an
        edge lane by more than half its width, the virtual slot ``shift = round((d - c) / w)``
        widths beyond it.

        Returns:
            Lane rows ``(n,)`` (indices into :attr:`lanes`) and shifts ``(n,)``.
        """
        s = np.ascontiguousarray(s, dtype=np.float64).reshape(-1)
        d = np.ascontiguousarray(d, dtype=np.float64).reshape(-1)
        row, shift = np.empty(len(s), dtype=np.int64), np.empty(len(s), dtype=np.int64)
        _nearest_kernel(s, d, self._offsets, self._stations, self._values, self._start,
                        self._end, self._bounded, row, shift)
        return row, shift

    def slot_geometry(self, s: np.ndarray, row: np.ndarray, shift: np.ndarray) -> SlotGeometry:
        """Centre, width, slope and bend of slots ``(row, shift)`` at stations ``s``."""
        s = np.ascontiguousarray(s, dtype=np.float64).reshape(-1)
        row = np.ascontiguousarray(row, dtype=np.int64).reshape(-1)
        shift = np.ascontiguousarray(shift, dtype=np.int64).reshape(-1)
        n = len(s)
        centre, width, slope, bend = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        _geometry_kernel(s, row, shift, self._offsets, self._stations, self._values, centre,
                         width, slope, bend)
        return SlotGeometry(centre, width, slope, bend)

    def neighbour_slot(self, s: np.ndarray, row: np.ndarray, shift: np.ndarray, side: int
                       ) -> tuple[np.ndarray, np.ndarray]:
        """The slot beside each slot on ``side`` (+1 left, -1 right), at stations ``s``.

        A lane of the map that exists there and whose centre lies more than half the slot's
        width to that side, the nearest such; otherwise, and from a virtual slot, the next
        virtual slot.
        """
        if side not in (1, -1):
            raise ValueError(f"side must be +1 or -1; got {side!r}")
        s = np.ascontiguousarray(s, dtype=np.float64).reshape(-1)
        row = np.ascontiguousarray(row, dtype=np.int64).reshape(-1)
        shift = np.ascontiguousarray(shift, dtype=np.int64).reshape(-1)
        new_row, new_shift = np.empty(len(s), dtype=np.int64), np.empty(len(s), dtype=np.int64)
        _neighbour_kernel(s, row, shift, side, self._offsets, self._stations, self._values,
                          self._start, self._end, self._bounded, new_row, new_shift)
        return new_row, new_shift
