"""The testbed's own road-frame CSV and its lane-map CSV (``docs/road_frame_csv.md``).

A trajectory file has the columns ``track_id, t, x, y`` (seconds, metres; ``x`` along the
direction of travel, ``y`` to the left) and optionally an integer ``lane`` growing to the left;
its lane map is a second file ``lane, centre, width`` in the same frame, read by
:func:`read_lanes_csv` into :meth:`LaneMap.straight
<behavior_id.core.roads.lane_map.LaneMap.straight>` (the road frame is the world frame). Without a
lanes file the map is estimated from the ``lane`` column
(:func:`~behavior_id.core.roads.lane_estimation.estimate_lane_map`); without either the reader
asks for one. Extra columns are ignored. A track's rows must be in time order; tracks may
interleave (a file written step by step). The sampling time is the most common time step
within the tracks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from behavior_id.adapters.recordings.recording_assembly import assemble
from behavior_id.adapters.recordings.table_reading import (
    numeric_column,
    read_table,
    require_columns,
)
from behavior_id.core.roads.lane_estimation import estimate_lane_map
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.recording import Recording

#: The columns of a road-frame trajectory file.
COLUMNS = ("track_id", "t", "x", "y")
#: The optional lane column.
LANE_COLUMN = "lane"
#: The columns of a lane-map file.
LANE_MAP_COLUMNS = ("lane", "centre", "width")


def estimated_lanes(name: str, xy: np.ndarray, lane: np.ndarray, **options: object
                    ) -> LaneMap:
    """The lane map estimated from the finite rows of road-frame positions and their lanes.

    Raises:
        ValueError: One line naming the file if no lane map can be estimated.
    """
    finite = np.isfinite(xy).all(axis=1)
    try:
        return estimate_lane_map(xy[finite, 0], xy[finite, 1], lane[finite],
                                 name=f"{name} (estimated)", **options)
    except ValueError as error:
        raise ValueError(f"{name}: cannot estimate a lane map from its lanes: {error}") from error


def read_lanes_csv(path: str | Path) -> LaneMap:
    """A lane-map CSV (``lane, centre, width``, one row per lane) as a straight lane map.

    Raises:
        ValueError: One line naming the file: unreadable, a missing column, no lanes, a lane
            id that is not a whole number or repeats, a centre that is not finite, a width
            that is not positive.
    """
    path = Path(path)
    name = path.name
    frame = read_table(path)
    require_columns(frame, name, LANE_MAP_COLUMNS, "a lane map")
    if not len(frame):
        raise ValueError(f"{name}: no lanes")
    ids = numeric_column(frame, "lane", name, integer=True)
    centre = numeric_column(frame, "centre", name)
    width = numeric_column(frame, "width", name)
    if len(np.unique(ids)) != len(ids):
        _, first, counts = np.unique(ids, return_index=True, return_counts=True)
        raise ValueError(f"{name}: lane {int(ids[first[np.argmax(counts > 1)]])} is listed "
                         f"twice")
    for column, values, good in (("centre", centre, np.isfinite(centre)),
                                 ("width", width, np.isfinite(width) & (width > 0))):
        if not good.all():
            i = int(np.argmin(good))
            raise ValueError(f"{name}: lane {int(ids[i])} has {column} {float(values[i])!r} (line "
                             f"{i + 2}); it must be finite{' and > 0' * (column == 'width')}")
    return LaneMap.straight(centre, width, ids.tolist(), name=name)


def read_road_frame_csv(path: str | Path, lanes: str | Path | LaneMap | None = None
                        ) -> list[Recording]:
    """A road-frame trajectory CSV as one recording.

    Args:
        path: The trajectory file (``.csv``, or compressed, e.g. ``.csv.gz``).
        lanes: Its lane map: a lane-map CSV, a :class:`LaneMap`, or ``None`` (estimated from
            the ``lane`` column).

    Raises:
        ValueError: One line naming the file and the problem: unreadable or malformed, a
            missing column, a value that is not a number, a lane that is not a whole number or
            not in the lane map, neither a lanes file nor a ``lane`` column, or any rule of
            :func:`~behavior_id.core.tracking.recording.check` (non-finite positions, time going
            back or repeating within a track, a lane map that does not cover the data, ...).
    """
    path = Path(path)
    name = path.name
    frame = read_table(path)
    require_columns(frame, name, COLUMNS, "a road-frame trajectory file")
    if not len(frame):
        raise ValueError(f"{name}: no trajectory rows")
    t = numeric_column(frame, "t", name)
    xy = np.column_stack([numeric_column(frame, "x", name), numeric_column(frame, "y", name)])
    lane = (numeric_column(frame, LANE_COLUMN, name, integer=True)
            if LANE_COLUMN in frame.columns else None)
    if isinstance(lanes, LaneMap):
        lane_map = lanes
    elif lanes is not None:
        lane_map = read_lanes_csv(lanes)
    elif lane is None:
        raise ValueError(f"{name}: no lane map: give a lanes file (--lanes, columns "
                         f"{', '.join(LANE_MAP_COLUMNS)}) or a '{LANE_COLUMN}' column to "
                         f"estimate it from")
    else:
        lane_map = estimated_lanes(name, xy, lane)
    if lane is not None and isinstance(lanes, str | Path):
        unknown = ~np.isin(lane, lane_map.lane_ids)
        if unknown.any():
            i = int(np.argmax(unknown))
            raise ValueError(f"{name}: lane {int(lane[i])} in line {i + 2} is not in the lane "
                             f"map {lane_map.name} (lanes {lane_map.lane_ids.tolist()})")
    return [assemble(name, frame["track_id"], t, xy, lane_map, lane=lane)]
