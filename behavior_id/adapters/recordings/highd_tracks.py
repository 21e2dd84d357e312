"""highD's recordings (``NN_tracks.csv`` with ``NN_tracksMeta.csv`` and ``NN_recordingMeta.csv``).

**Files.** ``NN_tracks.csv`` has one row per vehicle and frame (:data:`TRACKS_COLUMNS`),
``NN_tracksMeta.csv`` one per vehicle (:data:`TRACKS_META_COLUMNS`; ``drivingDirection`` 1 =
the upper lanes, driving towards ``-x``, 2 = the lower lanes, towards ``+x``) and
``NN_recordingMeta.csv`` one row (:data:`RECORDING_META_COLUMNS`; ``frameRate`` [Hz], 25, and
``upperLaneMarkings`` / ``lowerLaneMarkings``, the ``y`` [m] of each direction's lane markings
separated by ``;``). All three must lie side by side; every column of the published layout
must be present.

**Frame.** highD's coordinates are an image's: ``x`` to the right, ``y`` DOWN, and a vehicle's
``(x, y)`` is its bounding box's upper-left corner, ``width`` along ``x`` (its length) and
``height`` along ``y``. The ISO 8855 world frame of both directions is

    x_iso = x + width / 2,    y_iso = -(y + height / 2)    [m],

and ``t = frame / frameRate`` [s] (``dt = 1 / frameRate``, 0.04 s).

**Lanes.** Each direction is a recording with its own lane map (lane ids are highD's
``laneId``): with all markings ``m_1 < m_2 < ...`` (image ``y``, upper then lower), lane ``k``
lies between markings ``k - 1`` and ``k``, the median (between the last upper and the first
lower marking) being no lane, so a road with two lanes each way has lanes 2, 3 (upper) and
5, 6 (lower). Lanes are straight and parallel; their width is the gap of their markings.

* Lower lanes (direction 2, towards ``+x``): the reference runs from the origin along ``+x``,
  so the road frame is ``(s, d) = (x_iso, y_iso)``; a lane's centre is
  ``-(m_{k-1} + m_k) / 2``.
* Upper lanes (direction 1, towards ``-x``): the reference runs from ``(L, 0)`` to the
  origin, ``L`` [m] the recording's extent (the largest ``x + width``, rounded up to
  :data:`EXTENT_STEP`), so ``(s, d) = (L - x_iso, -y_iso)``: ``s`` grows along travel and
  ``d`` points to the left of travel (down the image); a lane's centre is
  ``(m_{k-1} + m_k) / 2``.

Vehicles of both directions drive at ``+vx`` in their own road frames.
"""

from __future__ import annotations

import re
from itertools import pairwise
from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.adapters.recordings.recording_assembly import assemble
from behavior_id.adapters.recordings.table_reading import (
    header_names,
    numeric_column,
    read_table,
    require_columns,
)
from behavior_id.core.roads.lane_map import Lane, LaneMap
from behavior_id.core.roads.reference_path import ReferencePath
from behavior_id.core.tracking.recording import Recording

TRACKS_COLUMNS = ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity",
                  "xAcceleration", "yAcceleration", "frontSightDistance", "backSightDistance",
                  "dhw", "thw", "ttc", "precedingXVelocity", "precedingId", "followingId",
                  "leftPrecedingId", "leftAlongsideId", "leftFollowingId", "rightPrecedingId",
                  "rightAlongsideId", "rightFollowingId", "laneId")
TRACKS_META_COLUMNS = ("id", "width", "height", "initialFrame", "finalFrame", "numFrames",
                       "class", "drivingDirection", "traveledDistance", "minXVelocity",
                       "maxXVelocity", "meanXVelocity", "minDHW", "minTHW", "minTTC",
                       "numLaneChanges")
RECORDING_META_COLUMNS = ("id", "frameRate", "locationId", "speedLimit", "month", "weekDay",
                          "startTime", "duration", "totalDrivenDistance", "totalDrivenTime",
                          "numVehicles", "numCars", "numTrucks", "upperLaneMarkings",
                          "lowerLaneMarkings")
#: The columns of a tracks file the reader parses (the others are only required to be there).
USED_COLUMNS = frozenset({"frame", "id", "x", "y", "width", "height", "laneId"})
#: How a tracks file is named: the recording's number, ``_tracks.csv``.
TRACKS_NAME = re.compile(r"^(\d+)_tracks\.csv$")
#: The upper reference's start ``L`` is the recording's extent rounded up to this [m].
EXTENT_STEP = 10.0
UPPER, LOWER = 1, 2


def tracks_files(path: str | Path) -> list[Path]:
    """The ``NN_tracks.csv`` files of a path: itself, or those in a folder (sorted).

    Raises:
        ValueError: If the path is neither such a file nor a folder holding one.
    """
    path = Path(path)
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if TRACKS_NAME.match(p.name))
        if not found:
            raise ValueError(f"{path.name}: the folder holds no highD NN_tracks.csv file")
        return found
    if not TRACKS_NAME.match(path.name):
        raise ValueError(f"{path.name}: a highD tracks file is named NN_tracks.csv")
    return [path]


def _markings(value: object, column: str, name: str) -> np.ndarray:
    """The ``;``-separated marking positions of a recordingMeta cell, increasing."""
    try:
        marks = np.array([float(v) for v in str(value).split(";")])
    except ValueError as error:
        raise ValueError(f"{name}: {column} must be ';'-separated numbers; got {value!r}"
                         ) from error
    if len(marks) < 2 or not np.all(np.isfinite(marks)) or np.any(np.diff(marks) <= 0):
        raise ValueError(f"{name}: {column} must hold two or more increasing finite y "
                         f"values; got {value!r}")
    return marks


def _lane_map(name: str, upper: np.ndarray, lower: np.ndarray, direction: int, extent: float
              ) -> LaneMap:
    """The lane map of one direction (module docstring)."""
    if direction == UPPER:
        reference = ReferencePath(np.array([[extent, 0.0], [0.0, 0.0]]))
        marks, first_id, sign = upper, 2, 1.0
    else:
        reference = ReferencePath(np.array([[0.0, 0.0], [extent, 0.0]]))
        marks, first_id, sign = lower, len(upper) + 2, -1.0
    lanes = [Lane(first_id + i, np.zeros(1), np.array([sign * 0.5 * (a + b)]),
                  np.array([b - a]))
             for i, (a, b) in enumerate(pairwise(marks))]
    return LaneMap(reference, lanes, name)


def read_highd_recording(tracks_path: Path) -> list[Recording]:
    """One highD recording (its three files) as one recording per driving direction.

    Raises:
        ValueError: One line naming the file: a missing companion file or column, a value
            that is not a number, a bad frame rate or lane marking, a track without
            metadata or with a driving direction other than 1 or 2, or any rule of
            :func:`~behavior_id.core.tracking.recording.check`.
    """
    name = tracks_path.name
    if not tracks_path.is_file():
        raise ValueError(f"{name}: no such file ({tracks_path})")
    number = TRACKS_NAME.match(name).group(1)
    meta_path = tracks_path.with_name(f"{number}_tracksMeta.csv")
    recording_path = tracks_path.with_name(f"{number}_recordingMeta.csv")
    for companion in (meta_path, recording_path):
        if not companion.is_file():
            raise ValueError(f"{name}: its companion {companion.name} is missing")
    info = read_table(recording_path)
    require_columns(info, recording_path.name, RECORDING_META_COLUMNS, "a highD recordingMeta")
    if len(info) != 1:
        raise ValueError(f"{recording_path.name}: must hold one row; has {len(info)}")
    rate = numeric_column(info, "frameRate", recording_path.name)[0]
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"{recording_path.name}: frameRate must be > 0; got {rate!r}")
    upper = _markings(info["upperLaneMarkings"].iloc[0], "upperLaneMarkings",
                      recording_path.name)
    lower = _markings(info["lowerLaneMarkings"].iloc[0], "lowerLaneMarkings",
                      recording_path.name)
    meta = read_table(meta_path)
    require_columns(meta, meta_path.name, TRACKS_META_COLUMNS, "a highD tracksMeta")
    meta_id = numeric_column(meta, "id", meta_path.name, integer=True)
    meta_direction = numeric_column(meta, "drivingDirection", meta_path.name, integer=True)
    bad = ~np.isin(meta_direction, (UPPER, LOWER))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{meta_path.name}: track {meta_id[i]} has drivingDirection "
                         f"{meta_direction[i]} (line {i + 2}); it must be 1 or 2")
    require_columns(pd.DataFrame(columns=header_names(tracks_path)), name, TRACKS_COLUMNS,
                    "a highD tracks file")
    tracks = read_table(tracks_path, usecols=lambda column: column.strip() in USED_COLUMNS)
    if not len(tracks):
        raise ValueError(f"{name}: no trajectory rows")
    frame = numeric_column(tracks, "frame", name)
    track = numeric_column(tracks, "id", name, integer=True)
    box = {c: numeric_column(tracks, c, name) for c in ("x", "y", "width", "height")}
    lane = numeric_column(tracks, "laneId", name, integer=True)
    row = np.searchsorted(np.sort(meta_id), track)
    sorted_ids = np.sort(meta_id)
    known = (row < len(sorted_ids)) & (sorted_ids[np.minimum(row, len(sorted_ids) - 1)]
                                       == track)
    if not known.all():
        i = int(np.argmin(known))
        raise ValueError(f"{name}: track {track[i]} (line {i + 2}) is not in {meta_path.name}")
    direction = meta_direction[np.argsort(meta_id)][row]
    xy = np.column_stack([box["x"] + 0.5 * box["width"], -(box["y"] + 0.5 * box["height"])])
    right_end = box["x"] + box["width"]
    right_end = right_end[np.isfinite(right_end)]
    extent = EXTENT_STEP * np.ceil(max(float(right_end.max(initial=0.0)), EXTENT_STEP)
                                   / EXTENT_STEP)
    recordings = []
    for side, label in ((UPPER, "upper lanes, towards -x"), (LOWER, "lower lanes, towards +x")):
        rows = np.flatnonzero(direction == side)
        if not rows.size:
            continue
        part = f"{name} ({label})"
        recordings.append(assemble(part, track[rows], frame[rows] / rate, xy[rows],
                                   _lane_map(part, upper, lower, side, float(extent)),
                                   dt=1.0 / rate, lane=lane[rows]))
    return recordings


def read_highd(path: str | Path) -> list[Recording]:
    """Every highD recording of a path (an ``NN_tracks.csv`` or a folder of them)."""
    return [recording for tracks in tracks_files(path)
            for recording in read_highd_recording(tracks)]
