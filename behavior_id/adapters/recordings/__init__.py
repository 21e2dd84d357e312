"""Readers of recorded trajectory data: each file becomes checked recordings.

:func:`read` reads one path in one of :data:`FORMATS` into one
:class:`~behavior_id.core.tracking.recording.Recording` per road and driving direction, each with
its lane map in the same ISO 8855 world frame and each passed through
:func:`~behavior_id.core.tracking.recording.check`:

* ``commonroad``: a CommonRoad scenario XML (:mod:`.commonroad_scenario`);
* ``ngsim``: an NGSIM raw trajectory file, lane map estimated from ``Lane_ID``
  (:mod:`.ngsim_trajectories`);
* ``highd``: a highD recording, ``NN_tracks.csv`` beside its two meta files, or a folder of
  them (:mod:`.highd_tracks`);
* ``csv``: the testbed's road-frame CSV with a lane-map CSV (:mod:`.road_frame_csv`,
  ``docs/road_frame_csv.md``).

Every failure is a ``ValueError`` with one line that names the file and the problem; nothing
is written.
"""

from __future__ import annotations

from pathlib import Path

from behavior_id.adapters.recordings.commonroad_scenario import read_commonroad
from behavior_id.adapters.recordings.highd_tracks import TRACKS_NAME, read_highd
from behavior_id.adapters.recordings.ngsim_trajectories import (
    headerless_layout,
    is_ngsim_header,
    read_ngsim,
)
from behavior_id.adapters.recordings.road_frame_csv import COLUMNS, read_road_frame_csv
from behavior_id.adapters.recordings.table_reading import first_line
from behavior_id.core.tracking.recording import Recording

FORMATS = ("commonroad", "ngsim", "highd", "csv")


def detect_format(path: str | Path) -> str:
    """The format of a path, from its name and, for other tables, its header row.

    ``.xml`` is ``commonroad``; ``NN_tracks.csv``, or a folder holding one, is ``highd``; a
    table whose header names NGSIM's ``Vehicle_ID, Frame_ID, Global_Time, Local_X, Local_Y,
    Lane_ID`` (any case), or a headerless text of 18 or 24 numbers a line, is ``ngsim``; a
    table whose header has ``track_id, t, x, y`` is ``csv``.

    Raises:
        ValueError: One line naming the path if it does not exist or is none of these.
    """
    path = Path(path)
    if path.is_dir():
        if any(TRACKS_NAME.match(p.name) for p in path.iterdir()):
            return "highd"
        raise ValueError(f"{path.name}: a folder, but it holds no highD NN_tracks.csv file")
    if not path.is_file():
        raise ValueError(f"{path.name}: no such file ({path})")
    if path.suffix.lower() == ".xml":
        return "commonroad"
    if TRACKS_NAME.match(path.name):
        return "highd"
    line = first_line(path)
    header = [field.strip().strip('"') for field in line.split(",")]
    if is_ngsim_header(header) or is_ngsim_header(line.split()) or headerless_layout(line):
        return "ngsim"
    if all(column in header for column in COLUMNS):
        return "csv"
    raise ValueError(f"{path.name}: unknown format (not .xml, not NN_tracks.csv, and its first "
                     f"line names neither NGSIM's columns nor track_id, t, x, y); give the "
                     f"format, one of {', '.join(FORMATS)}")


def read(path: str | Path, fmt: str | None = None, lanes: str | Path | None = None
         ) -> list[Recording]:
    """Read recorded trajectories: one checked recording per road and driving direction.

    Args:
        path: The file (or, for highD, the folder).
        fmt: One of :data:`FORMATS`, or ``None`` to detect it (:func:`detect_format`).
        lanes: A lane-map CSV (``lane, centre, width``) for the ``csv`` format.

    Raises:
        ValueError: One line naming the file and the problem: unknown format, a lanes file
            given for a format that has its own lane map, or any reader's error.
    """
    if fmt is None:
        fmt = detect_format(path)
    if fmt not in FORMATS:
        raise ValueError(f"{Path(path).name}: unknown format {fmt!r}; one of "
                         f"{', '.join(FORMATS)}")
    if lanes is not None and fmt != "csv":
        raise ValueError(f"{Path(path).name}: a lanes file is for the csv format; {fmt} "
                         f"brings its own lane map")
    if fmt == "commonroad":
        return read_commonroad(path)
    if fmt == "ngsim":
        return read_ngsim(path)
    if fmt == "highd":
        return read_highd(path)
    return read_road_frame_csv(path, lanes)
