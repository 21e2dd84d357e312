"""The origin lane of the lane-target models, kept per track on a lane map.

The :mod:`behavior_id.core.models.lane_target` models steer towards the origin lane's centre or its
neighbours'. The origin is a *slot* of the :class:`~behavior_id.core.roads.lane_map.LaneMap` (a
lane, or a virtual lane beyond an edge): a track is born in the slot nearest to its first
measurement, and it moves to another slot once its estimate is past the boundary and has arrived:
within
``settle_fraction`` widths of that slot's centre (the simulator's own "end of a lane change",
:mod:`behavior_id.core.truth.lane_change_events`), or no longer moving towards it (a vehicle that
turns back before settling has changed lanes twice). Crossing the boundary alone does not move it,
so the lane-change model keeps explaining the second half of the maneuver. When the origin moves,
the maneuver is over: every filter of the track restarts from the combined estimate (the
lane-keeping filter lagged the vehicle through the maneuver), and the lane-change weights above
``restart_weight`` go to straight.

After every step the models' lane geometry is set from the map at each track's estimated
station ``x``: the straight model keeps the origin's centre, slope and bend; the left and right
models target the neighbouring slots' (``start`` = origin centre, ``amplitude`` = target centre
minus origin centre). On a map of parallel lanes this changes nothing from step to step.

Dormant hypotheses, those below ``dormant_weight``, restart from the combined estimate every
step (:meth:`MMAEBank.restart_models`). Each step they then ask "does a lane change start
now?", instead of carrying a filter that a wrong model has pulled away from the vehicle: the
onset-free counterpart of IMM's mixing, without its mode-transition matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import real_number
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.lane_target import LaneTarget
from behavior_id.core.roads.lane_map import LaneMap, SlotGeometry

#: Lateral side of each lane-target model's target: straight 0, left +1, right -1.
SIDE = {"straight": 0, "left": 1, "right": -1}


@dataclass(frozen=True, eq=False)
class LaneReference:
    """The origin-lane rule above.

    Attributes:
        lane_map: The road's lanes.
        settle_fraction: Distance from a new slot's centre at which the origin moves there
            [widths], in (0, 0.5).
        restart_weight: Weight a lane-change model keeps when its maneuver is over.
        dormant_weight: Filters below this weight restart every step (0: never).
        noise_margin: Lateral velocity away from the new lane that counts as turning back
            [standard deviations of the estimate].
        reversal: Read a turn back after the crossing as the lane change back that it is
            (see :meth:`update`).
        bias_time: Time constant [s] of each track's own lateral offset in its lane (drivers
            keep one: on NGSIM US-101 the offsets differ between vehicles by 0.4 m, each
            vehicle's wanders by 0.15 m); the lane-keeping models steer to the lane's centre
            plus it. While the lane-keeping models hold more than half the weight, the offset
            follows the estimate's as an exponential average, within ``bias_limit`` lane
            widths; it starts at zero in a new lane. 0: no offset (the lane's centre).
        bias_limit: Largest offset [lane widths].
        curve_gain: The share of a bending lane's lateral acceleration the models expect the
            vehicle to follow: their ``bend`` is the lane's times it.
    """

    lane_map: LaneMap
    settle_fraction: float = 0.05
    restart_weight: float = 1e-3
    dormant_weight: float = 0.0
    noise_margin: float = 2.0
    reversal: bool = False
    bias_time: float = 0.0
    bias_limit: float = 0.25
    curve_gain: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.lane_map, LaneMap):
            raise ValueError(f"lane_map must be a LaneMap; got {self.lane_map!r}")
        if not 0.0 < real_number("settle_fraction", self.settle_fraction) < 0.5:
            raise ValueError(f"settle_fraction must be in (0, 0.5); got {self.settle_fraction!r}")
        if not 0.0 < real_number("restart_weight", self.restart_weight) < 1.0:
            raise ValueError(f"restart_weight must be in (0, 1); got {self.restart_weight!r}")
        if not 0.0 <= real_number("dormant_weight", self.dormant_weight) < 1.0:
            raise ValueError(f"dormant_weight must be in [0, 1); got {self.dormant_weight!r}")
        if real_number("noise_margin", self.noise_margin) < 0:
            raise ValueError(f"noise_margin must be >= 0; got {self.noise_margin!r}")
        if real_number("bias_time", self.bias_time) < 0:
            raise ValueError(f"bias_time must be >= 0; got {self.bias_time!r}")
        if not 0.0 <= real_number("bias_limit", self.bias_limit) < 0.5:
            raise ValueError(f"bias_limit must be in [0, 0.5); got {self.bias_limit!r}")

    def birth(self, x0: np.ndarray) -> np.ndarray:
        """Origin slots ``(k, 2)`` (lane row, shift) of new tracks at states ``x0`` ``(k, 4)``."""
        x0 = np.asarray(x0, dtype=np.float64)
        row, shift = self.lane_map.nearest_slot(x0[:, 0], x0[:, 2])
        return np.column_stack([row, shift])

    def update(self, slots: np.ndarray, x: np.ndarray, P: np.ndarray, log_w: np.ndarray,
               straight: int = 0, sides: tuple[int, ...] = (0, 1, -1),
               previous: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply the rule.

        A track whose estimate is past the boundary moves its origin to the new slot once it
        has settled there: then its lane change is over, and the lane-change weights above
        ``restart_weight`` go to the straight model. With ``reversal``, a track past the
        boundary that turns back (beyond ``noise_margin`` standard deviations) or whose bank
        holds the return to the old lane likelier than the move on (the lane-keeping models,
        which steer to the old lane's centre, outweigh the lane change towards the new one)
        also moves, and its weights go with their targets: the return becomes the lane change
        back to the old lane, the move on becomes keeping the new one. Without ``reversal``
        a turn back moves the origin as a settled track does. A turn back can also come
        with the crossing back, inside one step (the estimate is past the boundary at one
        sample and back in the old lane, moving home, at the next): with ``reversal`` and the
        previous step's nearest slots ``previous``, that is the same reversal.

        Args:
            slots: Origin slots per track ``(n, 2)`` (lane row, shift).
            x: Combined state estimates ``(n, 4)``.
            P: Their covariances ``(n, 4, 4)``.
            log_w: Normalised log-weights ``(n, M)``.
            straight: Column of the lane-keeping model that takes a finished lane change's
                weight.
            sides: Each model's target side (:data:`SIDE`).
            previous: The slots ``(n, 2)`` nearest to each track's estimate at the previous step
                (the previous call's last output); ``None``: not known.

        Returns:
            The new slots ``(n, 2)``, log-weights ``(n, M)``, the mask ``(n,)`` of tracks
            whose origin moved, and the slots ``(n, 2)`` nearest to the estimates now.
        """
        row, shift = self.lane_map.nearest_slot(x[:, 0], x[:, 2])
        nearest = np.column_stack([row, shift])
        past = (row != slots[:, 0]) | (shift != slots[:, 1])
        near = self.lane_map.slot_geometry(x[:, 0], row, shift)
        settled = np.abs(x[:, 2] - near.centre) <= self.settle_fraction * near.width
        # no longer moving towards the centre (along the lane), beyond the estimate's noise
        towards = np.sign(near.centre - x[:, 2]) * (x[:, 3] - near.slope * x[:, 1])
        margin = self.noise_margin * np.sqrt(np.maximum(P[:, 3, 3], 0.0))
        turned = towards < -margin
        new_log_w = np.array(log_w, dtype=np.float64)
        reversed_ = np.zeros(len(x), dtype=bool)
        side = np.asarray(sides)
        if self.reversal and (past.any() or previous is not None):
            origin = self.lane_map.slot_geometry(x[:, 0], slots[:, 0], slots[:, 1])
            direction = np.where(near.centre > origin.centre, 1, -1)  # of the lane change
            w = np.exp(log_w)
            back = w[:, side == 0].sum(axis=1)
            on = np.where(direction > 0, w[:, side == 1].sum(axis=1),
                          w[:, side == -1].sum(axis=1))
            reversed_ = past & ~settled & (turned | (back > on))
            if previous is not None:  # back across the boundary in one step, moving home
                before = np.asarray(previous, dtype=np.int64)
                was_past = (before[:, 0] != slots[:, 0]) | (before[:, 1] != slots[:, 1])
                home = np.sign(origin.centre - x[:, 2]) * (x[:, 3] - origin.slope * x[:, 1])
                across = was_past & ~past & (home > margin)
                if across.any():
                    left = self.lane_map.slot_geometry(x[:, 0], before[:, 0], before[:, 1])
                    direction = np.where(across, np.where(left.centre > origin.centre, 1, -1),
                                         direction)
                    row = np.where(across, before[:, 0], row)
                    shift = np.where(across, before[:, 1], shift)
                    reversed_ |= across
                    past = past | across
        moved = past & (settled | turned | reversed_)
        new_slots = np.where(moved[:, None], np.column_stack([row, shift]), slots)
        handed = moved & ~reversed_
        if handed.any():
            w = np.exp(log_w[handed])
            others = np.arange(w.shape[1]) != straight
            give = np.where(others, np.maximum(w - self.restart_weight, 0.0), 0.0)
            w = w - give
            w[:, straight] += give.sum(axis=1)
            new_log_w[handed] = np.log(np.maximum(w, np.finfo(float).tiny))
        if reversed_.any():
            new_log_w[reversed_] = self._reversed_weights(np.exp(log_w[reversed_]), side,
                                                          straight, direction[reversed_])
        if self.reversal and previous is not None:
            # a track back from past the boundary, not yet moving home beyond its noise nor
            # home, still counts as back from there: the turn may show a few steps later
            home_zone = np.abs(x[:, 2] - origin.centre) <= 0.25 * origin.width
            latched = was_past & ~past & ~home_zone
            nearest = np.where(latched[:, None], before, nearest)
        return new_slots, new_log_w, moved, nearest

    def _reversed_weights(self, w: np.ndarray, side: np.ndarray, straight: int,
                          direction: np.ndarray) -> np.ndarray:
        """Log-weights after a reversal: each hypothesis's weight follows its target lane.

        The old lane-keeping models (target: the old lane) become the lane change back, the
        lane change on (target: the new lane) the new lane's keeping (its first straight
        model), and a lane change the other way (beyond the old lane) joins the change back;
        the models whose new target nobody held keep ``restart_weight``.
        """
        out = np.full(w.shape, self.restart_weight)
        keep = w[:, side == 0].sum(axis=1)
        for d in (1, -1):
            rows = direction == d
            if not rows.any():
                continue
            back, on = np.flatnonzero(side == -d)[0], np.flatnonzero(side == d)[0]
            out[rows, back] += keep[rows] + w[rows][:, side == -d].sum(axis=1)
            out[rows, straight] += w[rows, on]
        out /= out.sum(axis=1, keepdims=True)
        return np.log(out)

    def geometry(self, x: np.ndarray, slots: np.ndarray, sides: tuple[int, ...],
                 bias: np.ndarray | None = None) -> np.ndarray:
        """The models' lane parameters per track: ``(n, M, 4)`` (start, amplitude, slope, bend).

        Args:
            x: Combined state estimates ``(n, 4)`` (their ``x`` is the station).
            slots: Origin slots ``(n, 2)``.
            sides: Each model's target side (:data:`SIDE`).
            bias: Each track's own offset in its lane ``(n,)`` [m] (see :attr:`bias_time`):
                the lane-keeping target is the origin's centre plus it, ``start``.
        """
        s = x[:, 0]
        origin = self.lane_map.slot_geometry(s, slots[:, 0], slots[:, 1])
        if bias is not None:
            origin = SlotGeometry(origin.centre + bias, origin.width, origin.slope, origin.bend)
        targets: dict[int, SlotGeometry] = {0: origin}
        for side in set(sides) - {0}:
            row, shift = self.lane_map.neighbour_slot(s, slots[:, 0], slots[:, 1], side)
            targets[side] = self.lane_map.slot_geometry(s, row, shift)
        out = np.empty((len(s), len(sides), 4))
        for j, side in enumerate(sides):
            target = targets[side]
            out[:, j, 0] = origin.centre
            out[:, j, 1] = target.centre - origin.centre if side else 0.0
            out[:, j, 2] = target.slope
            out[:, j, 3] = self.curve_gain * target.bend
        return out

    def apply(self, bank: MMAEBank, slots: np.ndarray, born: int | None = None,
              bias: np.ndarray | None = None, previous: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply :meth:`update`, the restarts and the lane geometry to a bank in place.

        Args:
            bank: A bank of :class:`~behavior_id.core.models.lane_target.LaneTarget` models.
            slots: Its tracks' origin slots ``(n, 2)``.
            born: How many tracks (the last ones) are new since the last call; ``None``: any
                may be. On a map whose lanes are all parallel to the reference, and without a
                lane-keeping offset, the geometry changes only with a slot, so it is set only
                then.
            bias: The tracks' own offsets in their lanes ``(n,)`` [m] (:attr:`bias_time`);
                ``None``: zero.
            previous: The slots nearest to the tracks' estimates at the previous call (its
                last output; a new track's: its origin); ``None``: not known.

        Returns:
            The new origin slots ``(n, 2)``, offsets ``(n,)`` and the slots ``(n, 2)`` nearest
            to the estimates now (the next call's ``previous``).
        """
        bias = np.zeros(bank.n_tracks) if bias is None else np.asarray(bias, np.float64)
        if bank.n_tracks == 0:
            return slots, bias, np.asarray(slots, dtype=np.int64).reshape(0, 2)
        sides = model_sides(bank)
        straight = sides.index(0)
        slots, log_w, moved, nearest = self.update(slots, bank.x, bank.P, bank.log_weights,
                                                   straight, sides, previous)
        if self.bias_time > 0:
            side = np.asarray(sides)
            origin = self.lane_map.slot_geometry(bank.x[:, 0], slots[:, 0], slots[:, 1])
            keeping = np.exp(log_w[:, side == 0]).sum(axis=1) > 0.5
            gain = min(bank.dt / self.bias_time, 1.0)  # b += (T / tau) (e - b)
            follow = bias + gain * (bank.x[:, 2] - origin.centre - bias)
            limit = self.bias_limit * origin.width
            bias = np.where(moved, 0.0, np.clip(np.where(keeping, follow, bias), -limit, limit))
        if (born is None or born > 0 or moved.any() or not self.lane_map.parallel
                or self.bias_time > 0):
            bank.set_lane_geometry(self.geometry(bank.x, slots, sides,
                                                 bias if self.bias_time > 0 else None))
        if moved.any():
            bank.restart_models(np.repeat(moved[:, None], bank.n_models, axis=1))
            bank.set_log_weights(log_w)
        if self.dormant_weight > 0:
            bank.restart_models(bank.weights < self.dormant_weight)
        return slots, bias, nearest


def model_sides(bank: MMAEBank) -> tuple[int, ...]:
    """Each model's target side (:data:`SIDE`); the bank must hold lane-target models only.

    Raises:
        ValueError: If a model is not a :class:`~behavior_id.core.models.lane_target.LaneTarget` or
            no model keeps the lane.
    """
    if not all(isinstance(m, LaneTarget) for m in bank.models):
        raise ValueError(f"the origin-lane rule needs LaneTarget models; got "
                         f"{[type(m).__name__ for m in bank.models]}")
    sides = tuple(SIDE[m.target] for m in bank.models)
    if 0 not in sides:
        raise ValueError("the origin-lane rule needs a straight (lane-keeping) model")
    return sides
