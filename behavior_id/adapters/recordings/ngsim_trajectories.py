"""NGSIM's raw vehicle trajectory files, with a lane map estimated from their lane ids.

**Layout.** The published columns, in feet and at 10 Hz: ``Vehicle_ID, Frame_ID,
Total_Frames, Global_Time, Local_X, Local_Y, Global_X, Global_Y, v_Length, v_Width, v_Class,
v_Vel, v_Acc, Lane_ID, Preceding, Following, Space_Headway, Time_Headway`` (:data:`COLUMNS`);
some releases add ``O_Zone, D_Zone, Int_ID, Section_ID, Direction, Movement`` after
``Lane_ID`` (:data:`ZONE_COLUMNS`) and a ``Location`` column (the data.transportation.gov
export of all sites). Either is read: a CSV whose header names the columns (any case, any
order, extra columns ignored), or the original whitespace-separated text without a header
in the published order (18 or 24 fields).

**Frame.** ``Local_Y`` runs along the road in the direction of travel and ``Local_X``
laterally from the road's left edge, so the ISO 8855 world frame (``y`` to the left) is

    x = 0.3048 Local_Y,    y = -0.3048 Local_X    [m],

and time ``t = (Global_Time - min Global_Time) / 1000`` [s] (milliseconds since the epoch in
the files), on the 0.1 s grid. Where a site's traffic moves towards ``-x`` (an arterial's
other direction, see **Roads**) its road frame is ``(s, d) = (-x, -y)``.

**Tracks.** A track is one ``Vehicle_ID``'s rows. NGSIM reuses an id for another vehicle in
another period (the three 15-minute periods of a site in one file): where the rows of one id
are more than :data:`MAX_TRACK_GAP` apart, each stretch is a track of its own, and then every
track id is a string, ``"<Vehicle_ID>"`` or ``"<Vehicle_ID>#<k>"`` for the ``k``-th stretch
(``k = 1, 2, ...``) of a reused id; otherwise the ids are the integer ``Vehicle_ID``.

**Roads.** One recording per ``Location`` (where the column exists) and, where the
``Direction`` column holds more than one value, per direction.

**Lanes.** The per-row lane is ``Lane_ID`` (1 the leftmost lane). The files have no lane map;
:func:`~behavior_id.core.roads.lane_estimation.estimate_lane_map` estimates one from the positions
and ``Lane_ID``: every id is a lane (lane id = ``Lane_ID``) whose centre follows its vehicles'
binned median lateral position along the road and exists where they drive. On US-101 the
auxiliary lane (6) is a lane like the others, beginning and ending where its data do; the
on-ramp (7) and the off-ramp (8) are lanes whose centres bend in from the right (the ramp's
vehicles' median position) and which end (begin) where their data stop (start); their
widths, like the others', come from the gaps to the neighbouring centres. A vehicle on a ramp
is tracked like any other; when it merges, its ``Lane_ID`` switches from 7 to 6.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.adapters.recordings.recording_assembly import assemble
from behavior_id.adapters.recordings.road_frame_csv import estimated_lanes
from behavior_id.adapters.recordings.table_reading import (
    first_line,
    header_names,
    numeric_column,
    read_table,
    require_columns,
)
from behavior_id.core.roads.lane_estimation import straight_reference
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.recording import Recording

#: The published columns of an NGSIM trajectory file, in order.
COLUMNS = ("Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y",
           "Global_X", "Global_Y", "v_Length", "v_Width", "v_Class", "v_Vel", "v_Acc",
           "Lane_ID", "Preceding", "Following", "Space_Headway", "Time_Headway")
#: The columns some releases add after ``Lane_ID``.
ZONE_COLUMNS = ("O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction", "Movement")
#: The columns of the 24-field release, in order.
COLUMNS_WITH_ZONES = COLUMNS[:14] + ZONE_COLUMNS + COLUMNS[14:]
#: The columns a header must name to be read as NGSIM (the others are not used).
KEY_COLUMNS = ("Vehicle_ID", "Frame_ID", "Global_Time", "Local_X", "Local_Y", "Lane_ID")
#: The columns the reader parses (lower case); the others are only required to be there.
USED_COLUMNS = frozenset({"vehicle_id", "global_time", "local_x", "local_y", "lane_id",
                          "location", "direction"})
#: Metres per foot.
FOOT = 0.3048
#: Sampling time of NGSIM [s] (10 Hz).
FRAME_TIME = 0.1
#: Largest time gap [s] within one vehicle's track; a longer one starts another track.
MAX_TRACK_GAP = 1.0


def is_ngsim_header(names: list[str]) -> bool:
    """Whether a header row names NGSIM's key columns (any case)."""
    lower = {name.strip().lower() for name in names}
    return all(column.lower() in lower for column in KEY_COLUMNS)


def headerless_layout(first_line: str) -> tuple[str, ...] | None:
    """The published column order of a headerless file whose first line is this, if any.

    18 or 24 whitespace-separated numbers; ``None`` otherwise.
    """
    fields = first_line.split()
    try:
        [float(field) for field in fields]
    except ValueError:
        return None
    return {len(COLUMNS): COLUMNS, len(COLUMNS_WITH_ZONES): COLUMNS_WITH_ZONES}.get(len(fields))


def _track_keys(vehicle: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Track key per row: the vehicle id, or ``"<id>#<k>"`` where an id is reused."""
    order = np.argsort(vehicle, kind="stable")
    v, tt = vehicle[order], t[order]
    vehicle_start = np.concatenate([[True], v[1:] != v[:-1]])
    new_piece = vehicle_start | np.concatenate([[False], np.abs(np.diff(tt)) > MAX_TRACK_GAP])
    if np.array_equal(new_piece, vehicle_start):
        return vehicle
    # per piece (a few thousand, not per row): its vehicle, its number k, whether reused
    starts = vehicle_start[new_piece]
    owner = np.cumsum(starts) - 1
    k = np.arange(len(starts)) - np.flatnonzero(starts)[owner] + 1
    reused = np.bincount(owner)[owner] > 1
    text = np.array([f"{vid}#{number}" if split else str(vid) for vid, number, split
                     in zip(v[new_piece].tolist(), k.tolist(), reused.tolist(), strict=True)],
                    dtype=object)
    keys = np.empty(len(vehicle), dtype=object)
    keys[order] = text[np.cumsum(new_piece) - 1]
    return keys


def read_ngsim(path: str | Path) -> list[Recording]:
    """An NGSIM trajectory file as one recording per road and direction (module docstring).

    Raises:
        ValueError: One line naming the file: unreadable or malformed, a missing column, a
            value that is not a number, or any rule of
            :func:`~behavior_id.core.tracking.recording.check` (duplicated (vehicle, time), time off
            the 0.1 s grid, non-finite positions, ...).
    """
    path = Path(path)
    name = path.name
    line = first_line(path)
    layout = headerless_layout(line)
    sep = "," if layout is None and "," in line else r"\s+"
    canonical = {column.lower(): column for column in (*COLUMNS_WITH_ZONES, "Location")}
    header = list(layout) if layout else [canonical.get(c.lower(), c)
                                          for c in header_names(path, sep)]
    require_columns(pd.DataFrame(columns=header), name, COLUMNS, "an NGSIM trajectory file")
    frame = read_table(path, sep=sep, names=layout,
                       usecols=lambda column: str(column).strip().lower() in USED_COLUMNS)
    frame = frame.rename(columns={c: canonical.get(c.lower(), c) for c in frame.columns})
    if not len(frame):
        raise ValueError(f"{name}: no trajectory rows")
    vehicle = numeric_column(frame, "Vehicle_ID", name, integer=True)
    global_time = numeric_column(frame, "Global_Time", name)
    local_x = numeric_column(frame, "Local_X", name)
    local_y = numeric_column(frame, "Local_Y", name)
    lane = numeric_column(frame, "Lane_ID", name, integer=True)
    if not np.isfinite(global_time).all():
        i = int(np.argmin(np.isfinite(global_time)))
        raise ValueError(f"{name}: Global_Time is not finite in line {i + 2}")
    t = (global_time - global_time.min()) / 1000.0
    xy = np.column_stack([FOOT * local_y, -FOOT * local_x])
    keys = []
    if "Location" in frame.columns:
        keys.append(frame["Location"].astype(str))
    if "Direction" in frame.columns and frame["Direction"].nunique(dropna=False) > 1:
        keys.append("direction " + frame["Direction"].astype(str))
    if not keys:
        return [_road(name, vehicle, t, xy, lane)]
    label = keys[0] if len(keys) == 1 else keys[0] + ", " + keys[1]
    codes, labels = pd.factorize(label)
    recordings = []
    for k, text in enumerate(labels):
        rows = np.flatnonzero(codes == k)
        recordings.append(_road(f"{name} ({text})", vehicle[rows], t[rows], xy[rows],
                                lane[rows]))
    return recordings


def _travel_heading(keys: np.ndarray, t: np.ndarray, x: np.ndarray) -> int:
    """+1 if most vehicles move towards ``+x`` (first to last sample), else -1."""
    finite = np.isfinite(x)
    if not finite.any():
        return 1
    codes, _ = pd.factorize(keys[finite])
    order = np.lexsort((t[finite], codes))
    c, x = codes[order], x[finite][order]
    start = np.flatnonzero(np.concatenate([[True], c[1:] != c[:-1]]))
    end = np.concatenate([start[1:], [len(c)]]) - 1
    return -1 if np.median(np.sign(x[end] - x[start])) < 0 else 1


def _road(name: str, vehicle: np.ndarray, t: np.ndarray, xy: np.ndarray, lane: np.ndarray
          ) -> Recording:
    """One road's rows as a recording with its estimated lane map."""
    keys = _track_keys(vehicle, t)
    heading = _travel_heading(keys, t, xy[:, 0])
    road_frame = xy * heading
    lanes = estimated_lanes(name, road_frame, lane)
    if heading == -1:
        lanes = LaneMap(straight_reference(float(np.nanmax(road_frame[:, 0])), -1),
                        lanes.lanes, lanes.name)
    return assemble(name, keys, t, xy, lanes, dt=FRAME_TIME, lane=lane)
