"""Lane-change events from per-step lane truth: onset, boundary crossing, end, direction, abort.

Truth per step and vehicle (arrays of equal length, sorted by vehicle then step):

* ``lane``: index of the lane the vehicle is in (the closest lane);
* ``target``: index of its target lane on the same road segment;
* ``side``: where the target lies, +1 left, -1 right (ISO 8855: left is +y), 0 if it is the
  current lane or on another road segment (route following, not a lane change);
* ``target_offset``: lateral distance from the target lane's centre [m].

An event's **onset** is the step at which the target lane changes away from the current lane;
its **crossing** the first step at which the vehicle's lane is the target (highway-env takes the
closest lane, so this is when the centre crosses the boundary); its **end** the first step at
which it is within ``end_fraction`` lane widths of the target's centre. A target that changes
before the crossing makes the event **aborted**; one that changes after it ends the event there
and starts the next lane change (a chained maneuver). Either way the end is the step of the
change.
Events that start before ``warmup`` steps of tracking, or are still running when the vehicle is
last seen, are left out.
"""

from __future__ import annotations

import numpy as np

EVENT_FIELDS = ("vehicle", "onset", "crossing", "end", "direction", "aborted")


def lane_change_events(vehicle: np.ndarray, step: np.ndarray, lane: np.ndarray,
                       target: np.ndarray, side: np.ndarray, target_offset: np.ndarray,
                       lane_width: float, *, end_fraction: float = 0.1,
                       warmup: int = 0) -> dict[str, np.ndarray]:
    """Extract lane-change events.

    Args:
        vehicle, step: Vehicle id and step index of each row, sorted by (vehicle, step); a gap in
            a vehicle's steps (out of view) starts a new tracked segment.
        lane, target, side, target_offset: Truth per row, as in the module docstring.
        lane_width: Lane width [m].
        end_fraction: End criterion, in lane widths from the target's centre.
        warmup: Steps a vehicle must be tracked before an onset counts.

    Returns:
        Arrays keyed by :data:`EVENT_FIELDS`; ``crossing`` is -1 when it never happened.
    """
    events: dict[str, list] = {name: [] for name in EVENT_FIELDS}
    boundaries = np.flatnonzero((np.diff(vehicle) != 0) | (np.diff(step) != 1)) + 1
    for seg in np.split(np.arange(len(step)), boundaries):
        if not seg.size:
            continue
        first_step = step[seg[0]]
        open_event = None
        for i in seg:
            if open_event is None:
                starts = side[i] != 0 and (i == seg[0] or side[i - 1] == 0 or
                                           target[i] != target[i - 1])
                if starts and i != seg[0] and step[i] - first_step >= warmup:
                    open_event = {"vehicle": vehicle[i], "onset": step[i], "crossing": -1,
                                  "direction": int(side[i]), "target": target[i]}
                continue
            if target[i] != open_event["target"]:
                # before the crossing the maneuver is aborted; after it, the vehicle is in the
                # target lane and a new target starts the next (chained) lane change
                _close(events, open_event, step[i], aborted=open_event["crossing"] < 0)
                open_event = None
                if side[i] != 0:
                    open_event = {"vehicle": vehicle[i], "onset": step[i], "crossing": -1,
                                  "direction": int(side[i]), "target": target[i]}
                continue
            if open_event["crossing"] < 0 and lane[i] == open_event["target"]:
                open_event["crossing"] = step[i]
            if lane[i] == open_event["target"] and \
                    abs(target_offset[i]) <= end_fraction * lane_width:
                _close(events, open_event, step[i], aborted=False)
                open_event = None
    return {name: np.asarray(values, dtype=bool if name == "aborted" else np.int64)
            for name, values in events.items()}


def _close(events: dict[str, list], event: dict, end: int, *, aborted: bool) -> None:
    for name in ("vehicle", "onset", "crossing", "direction"):
        events[name].append(event[name])
    events["end"].append(end)
    events["aborted"].append(aborted)
