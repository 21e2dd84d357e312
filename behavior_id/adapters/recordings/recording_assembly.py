"""A checked :class:`~behavior_id.core.tracking.recording.Recording` from per-row columns of a file.

Every reader ends in :func:`assemble`: the source's track keys become track indices in the
order in which the tracks first appear (``pandas.factorize``, by hashing, without sorting);
rows are grouped by track with a stable sort (skipped when the file already groups them), so
that a track's rows keep the file's order and a time that goes back within a track is reported
by :func:`~behavior_id.core.tracking.recording.check` instead of being sorted away; the sampling
time is the source's where it has one, else
:func:`~behavior_id.core.tracking.recording.sampling_time`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.recording import Recording, check, sampling_time


def track_codes(track_key: object) -> tuple[np.ndarray, np.ndarray]:
    """Track index per row (in order of first appearance) and each track's key."""
    codes, keys = pd.factorize(np.asarray(track_key), sort=False)
    return codes.astype(np.int64), np.asarray(keys)


def assemble(name: str, track_key: object, t: np.ndarray, xy: np.ndarray, lanes: LaneMap, *,
             dt: float | None = None, lane: np.ndarray | None = None) -> Recording:
    """Group rows by track (stable), find the sampling time, build and check the recording.

    Args:
        name: The recording's name (the file's name first: every message starts with it).
        track_key: The source's track id per row ``(n,)``.
        t: Time per row ``(n,)`` [s].
        xy: ISO world position per row ``(n, 2)`` [m].
        lanes: The road's lane map in the same frame.
        dt: The source's sampling time [s], or ``None`` (the most common step in the tracks).
        lane: The source's lane id per row, or ``None``.

    Raises:
        ValueError: One line starting with ``name``: no rows, no track with two samples
            (``dt`` unknown), or any rule of :func:`~behavior_id.core.tracking.recording.check`.
    """
    t = np.asarray(t, dtype=np.float64)
    if not len(t):
        raise ValueError(f"{name}: no trajectory rows")
    track, keys = track_codes(track_key)
    if np.any(track[1:] < track[:-1]):
        order = np.argsort(track, kind="stable")
        track, t, xy = track[order], t[order], np.asarray(xy)[order]
        lane = None if lane is None else np.asarray(lane)[order]
    if dt is None:
        try:
            dt = sampling_time(t, track)
        except ValueError as error:
            raise ValueError(f"{name}: {error}") from error
    recording = Recording(name, track, keys, t, np.ascontiguousarray(xy, dtype=np.float64),
                          lanes, float(dt), lane)
    return check(recording)
