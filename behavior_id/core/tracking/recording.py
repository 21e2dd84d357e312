"""Recorded trajectories of one road: the input of a replay, whatever their source.

A :class:`Recording` holds one row per track and sample, sorted by track then time, in one
world frame (ISO 8855: ``y`` to the left of ``x``), with the road's
:class:`~behavior_id.core.roads.lane_map.LaneMap`. Readers of recorded data (CommonRoad, NGSIM,
highD, the testbed's road-frame CSV) and simulators both produce it; :func:`check` is the one
place its rules are enforced, with one-line messages that name the source and the problem.

Sample times lie on a grid of the recording's sampling time ``dt``: a track's samples are
``t_0 + k dt``, and a missing ``k`` between its first and last sample is a sample at which
the vehicle was not measured (the bank predicts through it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.roads.lane_map import LaneMap

#: How far a sample time may lie from its grid point, as a fraction of ``dt``.
GRID_TOLERANCE = 0.05
#: How far beyond the ends of its lanes a recorded position may lie along the road [m].
MAP_END_MARGIN = 50.0


@dataclass(frozen=True, eq=False)
class Recording:
    """Trajectories of one road.

    Attributes:
        name: Where it comes from (a file name, with the road or driving direction if the
            source holds several), for messages and tables.
        track: Track index per row ``(n,)``, ``0 .. len(track_ids) - 1``.
        track_ids: The source's own id of each track ``(K,)`` (numbers or strings).
        t: Sample time per row ``(n,)`` [s].
        xy: World position per row ``(n, 2)`` [m], ISO 8855 (``y`` to the left of ``x``).
        lanes: The road's lane map, in the same world frame.
        dt: Sampling time [s].
        lane: The source's lane id per row ``(n,)`` where it has one (else ``None``).
        direction: +1 per track ``(K,)`` for traffic in the lane map's direction, -1 against
            it (else ``None``: all +1).
    """

    name: str
    track: np.ndarray
    track_ids: np.ndarray
    t: np.ndarray
    xy: np.ndarray
    lanes: LaneMap
    dt: float
    lane: np.ndarray | None = None
    direction: np.ndarray | None = None

    @property
    def n_rows(self) -> int:
        """Number of rows (vehicle-samples)."""
        return len(self.t)

    @property
    def n_tracks(self) -> int:
        """Number of tracks."""
        return len(self.track_ids)

    def step(self) -> np.ndarray:
        """Grid index ``round((t - t_min) / dt)`` of each row ``(n,)``."""
        t0 = float(self.t.min()) if len(self.t) else 0.0
        return np.rint((self.t - t0) / self.dt).astype(np.int64)


def sampling_time(t: np.ndarray, track: np.ndarray) -> float:
    """The sampling time of a recording: the most common time step within its tracks [s].

    Steps are rounded to 1 ns; steps that are not positive (a repeated or a backward time,
    which :func:`check` reports) and non-finite ones do not count.

    Raises:
        ValueError: If no track has two samples at increasing times.
    """
    same = track[1:] == track[:-1]
    steps = np.diff(t)[same]
    steps = steps[np.isfinite(steps) & (steps > 0)]
    if not steps.size:
        raise ValueError("no track has two samples at increasing times, so the sampling time "
                         "is unknown")
    values, counts = np.unique(np.round(steps, 9), return_counts=True)
    return float(values[np.argmax(counts)])


def _track_id(recording: Recording, row: int) -> str:
    """The source's id of a row's track, as Python shows it (``7``, ``'398#2'``)."""
    value = recording.track_ids[recording.track[row]]
    return repr(value.item() if isinstance(value, np.generic) else value)


def _edge_gap(lanes: LaneMap, road: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How far road-frame positions lie beyond the nearest lane's edge, and the widest lane.

    The distance [m] (< 0 inside a lane) is to the lanes that exist at each station (to all
    where none does); the width [m] is the widest lane's there.
    """
    centre, width, covers = lanes.centres_at(road[:, 0])
    covers |= ~covers.any(axis=1, keepdims=True)
    gap = np.where(covers, np.abs(road[:, 1:2] - centre) - 0.5 * width, np.inf).min(axis=1)
    return gap, np.max(width, axis=1)


def _beyond_the_lanes(lanes: LaneMap, road: np.ndarray) -> np.ndarray:
    """Whether each road-frame position lies more than a lane beyond the nearest lane's edge.

    More than the widest lane's width: a vehicle may stray onto a shoulder, not a lane beyond
    the road.

    Where every lane is parallel to the reference and without ends, that is ``d`` outside the
    union of the closed intervals ``[c - w / 2 - W, c + w / 2 + W]`` (``W`` the widest lane),
    found by bisection over the merged intervals instead of a distance to every lane per row.
    """
    if not all(lane.constant and np.isinf(lane.start) and np.isinf(lane.end)
               for lane in lanes.lanes):
        gap, widest = _edge_gap(lanes, road)
        return gap > widest
    centre = np.array([lane.centre[0] for lane in lanes.lanes])
    width = np.array([lane.width[0] for lane in lanes.lanes])
    low, high = centre - 0.5 * width - width.max(), centre + 0.5 * width + width.max()
    order = np.argsort(low)
    merged_low, merged_high = [low[order[0]]], [high[order[0]]]
    for a, b in zip(low[order[1:]], high[order[1:]], strict=True):
        if a <= merged_high[-1]:
            merged_high[-1] = max(merged_high[-1], b)
        else:
            merged_low.append(a)
            merged_high.append(b)
    d = road[:, 1]
    k = np.searchsorted(np.array(merged_low), d, side="right") - 1
    return (k < 0) | (d > np.array(merged_high)[np.maximum(k, 0)])


def check(recording: Recording) -> Recording:
    """Enforce a recording's rules; return it unchanged.

    Raises:
        ValueError: One line naming the recording and the first problem found: shapes that
            disagree, no rows, a non-finite time or position, rows not grouped by track, a
            time that goes back within a track, a repeated (track, time), a time off
            the sampling grid, a bad ``dt``, or positions the lane map does not cover.
    """
    r, name = recording, recording.name
    n = len(r.t)
    if n == 0:
        raise ValueError(f"{name}: no trajectory rows")
    if r.track.shape != (n,) or r.xy.shape != (n, 2) or (r.lane is not None
                                                        and r.lane.shape != (n,)):
        raise ValueError(f"{name}: columns of unequal length (track {r.track.shape}, t "
                         f"{r.t.shape}, xy {r.xy.shape})")
    if not (np.isfinite(r.dt) and r.dt > 0):
        raise ValueError(f"{name}: sampling time must be > 0; got {r.dt!r}")
    bad = ~np.isfinite(r.t)
    if bad.any():
        raise ValueError(f"{name}: time is not finite in row {int(np.argmax(bad))} "
                         f"(track {_track_id(r, int(np.argmax(bad)))})")
    bad = ~np.isfinite(r.xy).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name}: position is not finite in row {i} (track "
                         f"{_track_id(r, i)}, t = {r.t[i]:g} s): {r.xy[i].tolist()}")
    if r.track.min() < 0 or r.track.max() >= len(r.track_ids):
        raise ValueError(f"{name}: track index out of range")
    # sorted by (track, t) iff the track never decreases and time never decreases within one
    same = r.track[1:] == r.track[:-1]
    gap = np.diff(r.t)
    unsorted = (r.track[1:] < r.track[:-1]) | (same & (gap < 0))
    if unsorted.any():
        i = int(np.argmax(unsorted)) + 1
        if r.track[i] < r.track[i - 1]:
            raise ValueError(f"{name}: rows are not grouped by track (track "
                             f"{_track_id(r, i)} at row {i} follows track "
                             f"{_track_id(r, i - 1)})")
        raise ValueError(f"{name}: rows are not in time order within their track (track "
                         f"{_track_id(r, i)} goes back in time from t = "
                         f"{r.t[i - 1]:g} s to {r.t[i]:g} s at row {i})")
    repeat = same & (gap == 0)
    if repeat.any():
        i = int(np.argmax(repeat)) + 1
        raise ValueError(f"{name}: track {_track_id(r, i)} repeats time at t = "
                         f"{r.t[i]:g} s (row {i})")
    off = np.abs(r.t - (np.min(r.t) + r.step() * r.dt)) > GRID_TOLERANCE * r.dt
    if off.any():
        i = int(np.argmax(off))
        raise ValueError(f"{name}: t = {r.t[i]:.6g} s (track {_track_id(r, i)}) is "
                         f"not on the sampling grid of dt = {r.dt:g} s")
    road = r.lanes.to_road(r.xy)
    first = min(lane.start for lane in r.lanes.lanes) - MAP_END_MARGIN
    last = max(lane.end for lane in r.lanes.lanes) + MAP_END_MARGIN
    beyond = (road[:, 0] < first) | (road[:, 0] > last)
    if beyond.any():
        i = int(np.argmax(beyond))
        raise ValueError(f"{name}: the lane map does not cover track "
                         f"{_track_id(r, i)} at t = {r.t[i]:g} s: road frame x = "
                         f"{road[i, 0]:.1f} m lies beyond its lanes ({first + MAP_END_MARGIN:.1f}"
                         f" to {last - MAP_END_MARGIN:.1f} m)")
    outside = _beyond_the_lanes(r.lanes, road)
    if outside.any():
        i = int(np.argmax(outside))
        gap_d = _edge_gap(r.lanes, road[i:i + 1])[0][0]
        raise ValueError(f"{name}: the lane map does not cover track "
                         f"{_track_id(r, i)} at t = {r.t[i]:g} s: it is "
                         f"{gap_d:.2f} m beyond the nearest lane's edge (road frame "
                         f"x = {road[i, 0]:.1f} m, y = {road[i, 1]:.2f} m)")
    return recording
