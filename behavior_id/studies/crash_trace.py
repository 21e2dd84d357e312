"""Where a planner's crashes come from: the last seconds before each, and a cause.

:class:`CrashRecorder` keeps, step by step, what the planner saw and did: the time, the ego's
speed, target speed and lane, the action it chose, the risk map, and every track's estimate,
maneuver probabilities and pair risk (``info["tracks"]``). When the ego crashes,
:meth:`CrashRecorder.trace` finds the vehicle it hit (the nearest other vehicle highway-env
marked as crashed) and reads back, at 1 s and 3 s before the crash (:data:`LEADS`):

* the ego's action, speed and target speed, and its lowest target speed;
* the risk map's entry for that action: probability of collision, time to conflict, horizon
  class;
* the other vehicle's track: its position relative to the ego (the main bank's estimate), the
  probability the planner's prediction gave the maneuver it was actually making (a lane
  change into the ego's lane, else lane keeping: the bank's for the MMAE planner, 0 for a lane
  change under constant-velocity predictions, which take every track as going straight), and
  the pair's time to react.

:func:`cause` sorts each crash into one of :data:`CAUSES` by the first rule that holds:

1. ``ego_lane_change``: the ego changed lanes in the last 3 s, or moved more than
   :data:`EGO_SIDEWAYS` sideways on the way to another lane;
2. ``rear_ended_while_braking``: hit from behind while braking (``SLOWER`` chosen, or the speed
   fell by more than 1 m/s, in the last second);
3. ``rear_ended``: hit from behind otherwise;
4. ``cut_in_not_predicted``: the other came from a neighbouring lane into the ego's, and 1 s
   before the bank gave that lane change a probability below 0.5;
5. ``cut_in_not_avoided``: the same, with the lane change predicted;
6. ``faster_into_closing_gap``: the ego hit the vehicle ahead after choosing ``FASTER`` in the
   last 3 s;
7. ``speed_floor``: the ego hit the vehicle ahead at its lowest target speed 1 s before (the
   meta-actions could not slow it further);
8. ``conflict_not_seen``: the ego hit the vehicle ahead, and 1 s before the risk map saw no
   conflict for the chosen action within its horizon;
9. ``horizon_too_short``: the same 3 s before, with the conflict seen 1 s before;
10. ``other`` (among them a crash whose other party is not a vehicle).
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

from behavior_id.core.risk.risk_map import ACTIONS
from behavior_id.core.risk.risk_taxonomy import HORIZONS

#: Seconds before the crash at which the trace reads the planner's state.
LEADS = (1.0, 3.0)
#: Crash causes, in the order the rules test them (module doc).
CAUSES = ("ego_lane_change", "rear_ended_while_braking", "rear_ended", "cut_in_not_predicted",
          "cut_in_not_avoided", "faster_into_closing_gap", "speed_floor", "conflict_not_seen",
          "horizon_too_short", "other")
#: Sideways move [m] of the ego over the last 3 s that counts as its lane change, finished
#: or not.
EGO_SIDEWAYS = 1.0
#: Columns of ``plan_crashes.csv``.
TRACE_COLUMNS = ["policy", "seed", "time_s", "other_id", "other_kind", "dx_m", "dy_m",
                 "ego_speed_mps", "other_speed_mps", "lowest_target_speed_mps",
                 "ego_changed_lane", "other_changed_lane",
                 *[f"{name}_{lead:g}s" for lead in LEADS for name in (
                     "action", "ego_speed_mps", "target_speed_mps", "p_collision",
                     "time_to_conflict_s", "horizon", "other_dx_m", "other_dy_m",
                     "p_other_maneuver", "time_to_react_s")],
                 "cause"]


class CrashRecorder:
    """The last seconds of an episode, step by step, to trace a crash.

    Args:
        dt: Step [s].
        lane_width: Lane width [m] (a vehicle is in the ego's lane within half of it).
    """

    def __init__(self, dt: float, lane_width: float) -> None:
        self.dt = float(dt)
        self.lane_width = float(lane_width)
        self._steps: collections.deque[dict[str, Any]] = collections.deque(
            maxlen=round(max(LEADS) / self.dt) + 2)

    def record(self, time: float, action: int, ego: Any, ego_state: np.ndarray,
               risk_map: dict[str, np.ndarray], tracks: dict[str, np.ndarray]) -> None:
        """Keep one step: what the planner saw (``risk_map``, ``tracks``) and chose.

        Args:
            time: Simulation time [s] at which the action is chosen.
            action: The chosen action's index in :data:`ACTIONS`.
            ego: highway-env's ego vehicle.
            ego_state: The ego's road-frame state ``(x, vx, y, vy)``.
            risk_map: The observation's risk map (``p_collision``, ``time_to_conflict``,
                ``horizon``).
            tracks: ``info["tracks"]`` of that step.
        """
        self._steps.append({
            "time": float(time), "action": int(action), "speed": float(ego.speed),
            "target_speed": float(getattr(ego, "target_speed", np.nan)),
            "ego": np.array(ego_state, dtype=np.float64),
            "p_collision": np.array(risk_map["p_collision"], dtype=np.float64),
            "time_to_conflict": np.array(risk_map["time_to_conflict"], dtype=np.float64),
            "horizon": np.array(risk_map["horizon"]),
            "tracks": {k: np.array(v) for k, v in tracks.items()}})

    def _at(self, lead: float) -> dict[str, Any] | None:
        """The step ``lead`` seconds before the crash (``None`` before the first kept).

        The last step kept is the one whose action led to the crash, one step before it.
        """
        back = round(lead / self.dt) - 1
        return self._steps[-1 - back] if back < len(self._steps) else None

    def trace(self, policy: str, seed: int, time: float, other_id: int | None,
              other: Any, ego: Any, ego_state: np.ndarray, other_state: np.ndarray | None
              ) -> dict[str, Any]:
        """The crash's row of ``plan_crashes.csv`` (:data:`TRACE_COLUMNS`), with its cause.

        Args:
            policy, seed: The episode.
            time: Time of the crash [s].
            other_id: Observer id of the vehicle hit (``None`` if none was found).
            other: That highway-env vehicle (or ``None``).
            ego: highway-env's ego vehicle.
            ego_state: The ego's road-frame state at the crash.
            other_state: The other's road-frame ``(x, y)`` at the crash (or ``None``).
        """
        row: dict[str, Any] = dict.fromkeys(TRACE_COLUMNS, np.nan)
        row.update(policy=policy, seed=int(seed), time_s=float(time),
                   other_id=-1 if other_id is None else int(other_id),
                   other_kind="" if other is None else type(other).__name__,
                   ego_speed_mps=float(ego.speed),
                   other_speed_mps=np.nan if other is None else float(other.speed))
        if other_state is not None:
            row["dx_m"] = float(other_state[0] - ego_state[0])
            row["dy_m"] = float(other_state[1] - ego_state[2])
        speeds = getattr(ego, "target_speeds", None)
        if speeds is not None:
            row["lowest_target_speed_mps"] = float(speeds[0])
        first = self._at(max(LEADS))
        row["ego_changed_lane"] = bool(first is not None and (
            self._lane(first["ego"][2]) != self._lane(ego_state[2])
            or abs(first["ego"][2] - ego_state[2]) > EGO_SIDEWAYS))
        dy_before = np.nan
        for lead in LEADS:
            step = self._at(lead)
            if step is None:
                continue
            a = step["action"]
            row.update({
                f"action_{lead:g}s": ACTIONS[a], f"ego_speed_mps_{lead:g}s": step["speed"],
                f"target_speed_mps_{lead:g}s": step["target_speed"],
                f"p_collision_{lead:g}s": float(step["p_collision"][a]),
                f"time_to_conflict_s_{lead:g}s": float(step["time_to_conflict"][a]),
                f"horizon_{lead:g}s": HORIZONS[int(step["horizon"][a])]})
            tracks = step["tracks"]
            hit = np.flatnonzero(tracks["vehicle_id"] == row["other_id"])
            if hit.size:
                i = int(hit[0])
                dx = float(tracks["x"][i] - step["ego"][0])
                dy = float(tracks["y"][i] - step["ego"][2])
                row[f"other_dx_m_{lead:g}s"], row[f"other_dy_m_{lead:g}s"] = dx, dy
                if lead == max(LEADS):
                    dy_before = dy
                row[f"time_to_react_s_{lead:g}s"] = float(tracks["time_to_react_s"][i])
                row[f"p_other_maneuver_{lead:g}s"] = float(self._maneuver_probability(
                    tracks, i, dy))
        row["other_changed_lane"] = bool(np.isfinite(dy_before) and abs(dy_before)
                                         > 0.5 * self.lane_width and np.isfinite(row["dy_m"])
                                         and abs(row["dy_m"]) < 0.5 * self.lane_width)
        braking = [s for s in self._steps if s["time"] >= time - 1.0 - 1e-9]
        row["cause"] = cause(row, braking=bool(braking) and (
            any(ACTIONS[s["action"]] == "SLOWER" for s in braking)
            or braking[0]["speed"] - float(ego.speed) > 1.0),
            faster=any(ACTIONS[s["action"]] == "FASTER" for s in self._steps
                       if s["time"] >= time - max(LEADS) - 1e-9))
        assert list(row) == TRACE_COLUMNS, sorted(set(row) ^ set(TRACE_COLUMNS))
        return row

    def _lane(self, y: float) -> int:
        return int(np.round(y / self.lane_width))

    def _maneuver_probability(self, tracks: dict[str, np.ndarray], i: int, dy: float) -> float:
        """The recorded probability of the other's maneuver (:meth:`record`'s ``tracks``).

        Its lane change towards the ego's lane, or its lane keeping when it shares that lane.
        """
        if abs(dy) < 0.5 * self.lane_width:
            return float(tracks["p_straight"][i])
        # ISO y to the left: a vehicle to the ego's left (dy > 0) cuts in to its right
        return float(tracks["p_right"][i] if dy > 0 else tracks["p_left"][i])


def cause(row: dict[str, Any], *, braking: bool, faster: bool) -> str:
    """The first of :data:`CAUSES` whose rule holds for a trace row (module doc).

    Args:
        row: The trace row (:data:`TRACE_COLUMNS` without ``cause``).
        braking: The ego chose ``SLOWER`` or lost more than 1 m/s in the last second.
        faster: The ego chose ``FASTER`` in the last 3 s.
    """
    if row["ego_changed_lane"]:
        return "ego_lane_change"
    if not np.isfinite(row["dx_m"]):  # no vehicle found (an obstacle, say)
        return "other"
    if row["dx_m"] < 0:  # hit from behind
        return "rear_ended_while_braking" if braking else "rear_ended"
    if row["other_changed_lane"]:
        p = row[f"p_other_maneuver_{min(LEADS):g}s"]
        return "cut_in_not_predicted" if not (np.isfinite(p) and p >= 0.5) else (
            "cut_in_not_avoided")
    if faster:
        return "faster_into_closing_gap"
    speed, lowest = row[f"target_speed_mps_{min(LEADS):g}s"], row["lowest_target_speed_mps"]
    if np.isfinite(speed) and np.isfinite(lowest) and speed <= lowest + 1e-9:
        return "speed_floor"
    if row[f"horizon_{min(LEADS):g}s"] == "none":
        return "conflict_not_seen"
    if row[f"horizon_{max(LEADS):g}s"] == "none":
        return "horizon_too_short"
    return "other"
