"""The lane-keeping and lane-change stretches of trajectories, as offsets for a lateral fit.

:func:`lateral_segments` cuts tracks, given their truth
(:mod:`behavior_id.core.truth.position_truth`, or a simulator's), into the two kinds of segment that
:func:`~behavior_id.core.calibration.lateral_fit.fit_lateral` fits the lane-target models on:

* **lane keeping**: each run of straight-driving rows, as the offset ``d - c(s)`` from the
  centre of the lane the vehicle is in (its nearest lane of the map);
* **lane changes**: each completed lane change (scored, or too early in its track to be
  scored) from its onset to its end, as the offset from the centre of the lane it ends in
  (the lane-change model's target).

Rows outside these stretches are left out; a gap within a stretch is a NaN sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.roads.lane_map import LaneMap

#: The shortest stretch kept [samples].
MIN_SAMPLES = 10


@dataclass(frozen=True)
class LateralSegments:
    """Offsets [m] from the target lane's centre, one array per stretch.

    Attributes:
        keeping: Lane-keeping stretches.
        changing: Lane-change stretches (onset to end).
        keeping_input: Per lane-keeping stretch, the lateral acceleration of its lane's centre
            line ``c''(s) vx^2`` [m/s^2] (zero where the lane is parallel to the reference;
            ``vx`` from the positions), the input of the curve gain's fit.
    """

    keeping: list[np.ndarray]
    changing: list[np.ndarray]
    keeping_input: list[np.ndarray]


def lateral_segments(track: np.ndarray, step: np.ndarray, s: np.ndarray, d: np.ndarray,
                     lanes: LaneMap, straight: np.ndarray, events: dict[str, np.ndarray],
                     dt: float = 0.1) -> LateralSegments:
    """Cut tracks into lane-keeping and lane-change stretches (see the module docstring).

    Args:
        track, step: Track index and grid step per row, sorted by track then step.
        s, d: True road-frame positions per row [m] (NaN: not recorded).
        lanes: The road's lane map.
        straight: Straight-driving mask per row.
        events: Lane changes: ``track``, ``onset``, ``end`` (steps) and ``label``; the
            ``lane_change`` and ``early`` ones are used.
        dt: Sampling time [s].

    Returns:
        The stretches, each at least :data:`MIN_SAMPLES` long.
    """
    track, step = np.asarray(track), np.asarray(step, dtype=np.int64)
    s, d = np.asarray(s, dtype=np.float64), np.asarray(d, dtype=np.float64)
    ok = np.isfinite(s) & np.isfinite(d)
    keeping, changing, keeping_input = [], [], []
    if ok.any():
        row, shift = np.zeros(len(s), np.int64), np.zeros(len(s), np.int64)
        row[ok], shift[ok] = lanes.nearest_slot(s[ok], d[ok])
        centre, bend = np.full(len(s), np.nan), np.full(len(s), np.nan)
        geometry = lanes.slot_geometry(s[ok], row[ok], shift[ok])
        centre[ok], bend[ok] = geometry.centre, geometry.bend
        offset = d - centre
        # vx by central differences of s within each track (one-sided at its ends)
        same_next = np.concatenate([track[1:] == track[:-1], [False]])
        same_prev = np.concatenate([[False], track[1:] == track[:-1]])
        nxt = np.where(same_next, np.arange(len(s)) + 1, np.arange(len(s)))
        prv = np.where(same_prev, np.arange(len(s)) - 1, np.arange(len(s)))
        with np.errstate(invalid="ignore", divide="ignore"):
            vx = (s[nxt] - s[prv]) / ((step[nxt] - step[prv]) * dt)
        lane_accel = bend * vx * vx
        # lane keeping: runs of straight rows of one track in one slot
        run = straight & ok
        brk = np.flatnonzero(~run[1:] | ~run[:-1] | (track[1:] != track[:-1])
                             | (row[1:] != row[:-1]) | (shift[1:] != shift[:-1])
                             | (np.diff(step) != 1)) + 1
        for rows in np.split(np.arange(len(s)), brk):
            if run[rows].all() and len(rows) >= MIN_SAMPLES:
                keeping.append(offset[rows])
                keeping_input.append(np.nan_to_num(lane_accel[rows]))
    labels = np.asarray(events.get("label", []))
    for i in np.flatnonzero((labels == "lane_change") | (labels == "early")):
        rows = np.flatnonzero((track == events["track"][i]) & (step >= events["onset"][i])
                              & (step <= events["end"][i]))
        end = rows[ok[rows]]
        if len(rows) < MIN_SAMPLES or not len(end):
            continue
        last = end[-1]
        r, sh = lanes.nearest_slot(s[last:last + 1], d[last:last + 1])
        s_f = np.where(ok[rows], s[rows], s[last])
        centre = lanes.slot_geometry(s_f, np.full(len(rows), r[0]), np.full(len(rows), sh[0]))
        changing.append(np.where(ok[rows], d[rows] - centre.centre, np.nan))
    return LateralSegments(keeping, changing, keeping_input)
