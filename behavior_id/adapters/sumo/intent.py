"""Lane-change intent truth from SUMO's own lane-change state: target lane and side per step.

The testbed's events (:mod:`behavior_id.core.truth.lane_change_events`) read a maneuver from three
truth fields per step: the target lane, the side of the target (+1 left, -1 right, 0 none)
and the offset from the target's centre. Here they come from what SUMO exposes of the
maneuver it runs, not from positions:

* ``lane``: SUMO's lane index (``VAR_LANE_INDEX``), which changes when the vehicle's centre
  line enters the next lane (SUMO's definition of a lane change, as in its lanechange output);
* ``m``: the sign of SUMO's lateral speed (``VAR_SPEED_LAT``: the lateral speed the
  lane-change model commands for the step; ``|v_lat| <= 1e-9`` m/s is 0);
* ``wants(d)``: the lane-change model's state for direction ``d``
  (``vehicle.getLaneChangeState(id, d)[0]``, the state the model computed this step without
  TraCI) has SUMO's ``LCA_LEFT`` (``d = +1``) or ``LCA_RIGHT`` (``d = -1``), a lane-change
  reason (``LCA_STRATEGIC``, ``LCA_COOPERATIVE``, ``LCA_SPEEDGAIN``, ``LCA_KEEPRIGHT`` or
  ``LCA_TRACI``), and not ``LCA_SUBLANE`` (which SL2015 adds to a lateral move that stays in
  the current lane, e.g. aligning with the new lane's centre); blocked bits do not matter.
  ``LCA_UNKNOWN`` means the model did not evaluate that direction this step.

Each vehicle is in one of three modes; every step applies, in this order:

1. **settling** ``(d)`` (the target lane was entered): keeping when ``m != d`` (the lateral
   move is over). A *chained* lane change starts (changing ``(d, lane + d)``) when the move
   goes on with ``wants(d)`` past the centre of the lane it entered (SUMO's lateral offset
   ``posLat`` has the sign of ``d``): SL2015 sometimes moves two lanes in one go.
2. **changing** ``(d, T)``: the intent is *held* while ``wants(d)``, or while the state is
   ``LCA_UNKNOWN`` and it was held. When ``lane == T``: settling (the **crossing**). Before
   that, keeping (**aborted**) if the intent is no longer held, if SUMO moves the vehicle away
   from ``T`` with ``wants(-d)``, or if the vehicle is in neither ``T - d`` nor ``T``.
3. **keeping**: changing ``(m, lane + m)`` (the **onset**) when ``m != 0``, ``wants(m)`` and
   lane ``lane + m`` exists: SUMO has decided a lane change to that side and started to move.

While changing, ``target = T`` and ``side = d``; otherwise ``target = lane`` and
``side = 0``. ``target_offset`` is ``posLat`` (SUMO's lateral offset from its lane's centre,
positive to the left) less the target's offset from the vehicle's lane,
``d (w_lane + w_T) / 2``. The **end** of a lane change is then the testbed's: within 0.1 lane
widths of the target's centre after the crossing.

What SUMO does, and what the rule makes of it, as verified on ``scenarios/sumo_*.toml`` (4
lanes, 3000 veh/h, 10 Hz, default vType; 600 s recorded after the 120 s warm-up, seeds 1 and
2, about 73 vehicles in view; the lane index changes counted are those in view):

* **LC2013** with ``--lanechange.duration D`` (SUMO's continuous lane change): the state for
  the chosen side reads e.g. ``LCA_RIGHT | LCA_KEEPRIGHT`` at the step the lateral speed
  becomes ``w / D`` (0.7 m/s for 3.5 m and 5 s); during the maneuver both states are
  ``LCA_UNKNOWN`` (the model is not asked) and the lateral speed stays constant; SUMO moves
  the vehicle to the target lane at the midpoint (``posLat`` jumps from ``-w/2`` to ``+w/2``),
  and the lateral speed returns to 0 after ``D``. All 620 and 625 events completed, every one
  with the onset at the first lateral motion, the crossing 2.4 s and the testbed's end 4.4 s
  after it (62 lane changes per simulated minute, 0.85 per vehicle-minute); 620 of 692 and 625
  of 699 lane index changes were an event's crossing, and every other one came within 6 s of
  the vehicle's first or last step in view (a lane change begun before it came into view, or
  still running when it left, which the events leave out).
* **SL2015**: the lateral speed ramps by 0.1 m/s per step to ``maxSpeedLat`` and back; the
  state for the side of the move carries the reason without ``LCA_SUBLANE`` until the vehicle
  is nearly in the new lane, then with it (alignment with the new centre). The model often
  starts and stops: a vehicle that wants to keep right while a follower blocks it creeps
  right in steps of 1 cm, its state staying ``LCA_RIGHT | LCA_KEEPRIGHT``, so the held intent,
  not the lateral speed, spans the maneuver; and it dithers, moving 1-10 cm to one side and
  back as its left and right speed-gain wishes alternate, which makes short aborted events.
  Seeds 1 and 2 gave 610 and 656 completed events (61 and 66 per minute) and 210 and 202
  aborted ones (median 1.3 and 1.5 s; median lateral displacement 0.46 and 0.31 m). From
  onset to crossing took a median 2.1 s, to the end 3.6 s; 22 % took longer than 6 s (the
  creeping ones, up to 66 s). 610 of 649 and 656 of 690 lane index changes were a completed
  event's crossing, all but 5 and 2 of the others within 6 s of the vehicle's first or last
  step in view; the rest began before the vehicle came into view, or left it off its new
  lane's centre (SL2015 sometimes leaves a vehicle 1.2-1.5 m off it, so the testbed's end
  comes only with its next lane change).

In both, every completed event's lateral displacement from onset to end had the sign of its
direction, and SUMO reported no collision.
"""

from __future__ import annotations

import numpy as np
import traci.constants as tc

#: Reasons that make a lateral wish a lane change (SUMO's ``LaneChangeAction`` bits).
REASONS = (tc.LCA_STRATEGIC | tc.LCA_COOPERATIVE | tc.LCA_SPEEDGAIN | tc.LCA_KEEPRIGHT
           | tc.LCA_TRACI)
#: Lateral speeds at most this large [m/s] are no lateral motion.
STILL = 1e-9

KEEPING, CHANGING, SETTLING = 0, 1, 2


def wants(state: np.ndarray, direction: int | np.ndarray) -> np.ndarray:
    """Whether SUMO lane-change states ``(n,)`` ask for a lane change to ``direction``.

    See the module docstring: the side's bit, a lane-change reason, and no ``LCA_SUBLANE``.
    """
    state = np.asarray(state, dtype=np.int64)
    bit = np.where(np.asarray(direction) > 0, tc.LCA_LEFT, tc.LCA_RIGHT)
    return (((state & bit) != 0) & ((state & REASONS) != 0)
            & ((state & tc.LCA_SUBLANE) == 0) & ((state & tc.LCA_UNKNOWN) == 0))


class LaneChangeIntent:
    """The per-vehicle state machine of the module docstring, over many vehicles at once.

    Vehicles are *slots* ``0, 1, ...`` (the caller's numbering, e.g. in order of departure),
    each stepped once per simulation step while it is on the road.

    Args:
        lanes: Number of lanes (indices ``0 .. lanes - 1``).
        widths: Width of each lane [m] ``(lanes,)``.
    """

    def __init__(self, lanes: int, widths: np.ndarray) -> None:
        self.lanes = int(lanes)
        self.widths = np.asarray(widths, dtype=np.float64).reshape(self.lanes)
        self._mode = np.zeros(0, dtype=np.int8)
        self._side = np.zeros(0, dtype=np.int64)
        self._target = np.zeros(0, dtype=np.int64)
        self._held = np.zeros(0, dtype=bool)

    def _grow(self, slots: np.ndarray) -> None:
        need = int(slots.max()) + 1 if slots.size else 0
        if need > len(self._mode):
            extra = max(need, 2 * len(self._mode)) - len(self._mode)
            self._mode = np.concatenate([self._mode, np.zeros(extra, dtype=np.int8)])
            self._side = np.concatenate([self._side, np.zeros(extra, dtype=np.int64)])
            self._target = np.concatenate([self._target, np.zeros(extra, dtype=np.int64)])
            self._held = np.concatenate([self._held, np.zeros(extra, dtype=bool)])

    def needs_state(self, slots: np.ndarray, speed_lat: np.ndarray) -> np.ndarray:
        """Which of the vehicles ``slots`` need SUMO's lane-change states this step.

        A keeping vehicle without lateral motion cannot start a lane change, so its states
        are not read (each is a call into SUMO).
        """
        slots = np.asarray(slots, dtype=np.int64)
        self._grow(slots)
        return (self._mode[slots] != KEEPING) | (np.abs(speed_lat) > STILL)

    def step(self, slots: np.ndarray, lane: np.ndarray, pos_lat: np.ndarray,
             speed_lat: np.ndarray, left: np.ndarray, right: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance the vehicles ``slots`` by one step and return their truth.

        Args:
            slots: The vehicles ``(k,)``, unique.
            lane: SUMO's lane index of each ``(k,)``.
            pos_lat: SUMO's lateral offset from the lane's centre [m], positive left ``(k,)``.
            speed_lat: SUMO's lateral speed [m/s], positive left ``(k,)``.
            left, right: SUMO's lane-change states for +1 and -1 ``(k,)``; where
                :meth:`needs_state` is false they are not read (pass ``LCA_UNKNOWN``).

        Returns:
            ``target`` and ``side`` ``(k,)`` (int64) and ``target_offset`` ``(k,)`` [m].
        """
        slots = np.asarray(slots, dtype=np.int64)
        self._grow(slots)
        lane = np.asarray(lane, dtype=np.int64)
        pos_lat = np.asarray(pos_lat, dtype=np.float64)
        speed_lat = np.asarray(speed_lat, dtype=np.float64)
        left = np.asarray(left, dtype=np.int64)
        right = np.asarray(right, dtype=np.int64)
        moving = np.where(speed_lat > STILL, 1, np.where(speed_lat < -STILL, -1, 0))
        want_left, want_right = wants(left, 1), wants(right, -1)

        def want(direction: np.ndarray) -> np.ndarray:
            return np.where(direction > 0, want_left, np.where(direction < 0, want_right,
                                                                 False))

        mode, side = self._mode[slots].copy(), self._side[slots].copy()
        target, held = self._target[slots].copy(), self._held[slots].copy()
        exists = (lane + side >= 0) & (lane + side < self.lanes)
        # 1. settling: the move is over, or it goes on past the entered lane's centre
        settling = mode == SETTLING
        over = settling & (moving != side)
        chained = settling & ~over & want(side) & (pos_lat * side > 0) & exists
        mode[over] = KEEPING
        mode[chained], target[chained], held[chained] = CHANGING, lane[chained] + side[
            chained], True
        # 2. changing (those that were changing at the start of the step)
        changing = (self._mode[slots] == CHANGING)
        unknown = np.where(side > 0, (left & tc.LCA_UNKNOWN) != 0,
                           (right & tc.LCA_UNKNOWN) != 0)
        held = np.where(changing, want(side) | (unknown & held), held)
        crossed = changing & (lane == target)
        aborted = changing & ~crossed & ((lane != target - side) | ~held
                                         | ((moving == -side) & want(-side)))
        mode[crossed] = SETTLING
        mode[aborted] = KEEPING
        # 3. keeping: an onset
        ahead = lane + moving
        onset = ((mode == KEEPING) & (moving != 0) & want(moving) & (ahead >= 0)
                 & (ahead < self.lanes))
        mode[onset], side[onset], target[onset], held[onset] = CHANGING, moving[onset], ahead[
            onset], True
        self._mode[slots], self._side[slots] = mode, side
        self._target[slots], self._held[slots] = target, held
        active = mode == CHANGING
        out_target = np.where(active, target, lane)
        out_side = np.where(active, side, 0)
        gap = np.where(active, side * 0.5 * (self.widths[lane] + self.widths[
            np.clip(out_target, 0, self.lanes - 1)]), 0.0)
        return out_target.astype(np.int64), out_side.astype(np.int64), pos_lat - gap
