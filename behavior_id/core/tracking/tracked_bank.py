"""A bank whose tracks are keyed by stable vehicle ids: born on first sight, dropped when gone."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from behavior_id.core.filters.imm import IMMBank
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.motion_model import MotionModel
from behavior_id.core.tracking.lane_anchoring import LaneAnchoring
from behavior_id.core.tracking.lane_reference import LaneReference


class TrackedBank:
    """One :class:`MMAEBank` (or, with ``transition``, :class:`IMMBank`) row per tracked vehicle.

    Each :meth:`update` receives the ids in view and their measurements: tracks of ids no longer
    in view are dropped, new ids get a track initialised at their first measurement, and then
    every track is stepped at once. With ``anchoring``, the lane-change hypotheses are re-anchored
    after each step (:mod:`.lane_anchoring`); without it they stay anchored at the track's birth,
    as in the paper.

    Args:
        models: The motion models.
        dt: Sampling time [s].
        Q: Process noise ``(4, 4)`` or ``(M, 4, 4)``.
        R: Measurement noise ``(2, 2)``.
        P0: Initial covariance of a new track ``(4, 4)``.
        initial_speed: Prior longitudinal speed of a new track [m/s] (``P0`` sets its spread).
        weight_floor: The bank's weight floor.
        anchoring: Re-anchoring rules (:mod:`.lane_anchoring` for the sinusoids,
            :mod:`.lane_reference` for the lane-target models, which keeps each track's origin
            slot on its lane map in :attr:`slots`), or ``None`` for anchors fixed at track
            birth.
        transition: IMM's mode-transition matrix ``(M, M)``; given, the bank is an
            :class:`IMMBank` (which takes no weight floor), otherwise classic MMAE.
    """

    def __init__(self, models: Sequence[MotionModel], dt: float, Q: np.ndarray, R: np.ndarray,
                 P0: np.ndarray, initial_speed: float, *, weight_floor: float = 0.0,
                 anchoring: LaneAnchoring | LaneReference | None = None,
                 transition: np.ndarray | None = None) -> None:
        if transition is None:
            self.bank = MMAEBank(models, dt, Q, R, np.empty((0, 4)), P0,
                                 weight_floor=weight_floor, n_tracks=0)
        elif weight_floor:
            raise ValueError(f"an IMM bank takes no weight floor; got {weight_floor!r}")
        else:
            self.bank = IMMBank(models, dt, Q, R, np.empty((0, 4)), P0, transition=transition,
                                n_tracks=0)
        self.P0 = np.asarray(P0, dtype=np.float64)
        self.initial_speed = float(initial_speed)
        self.anchoring = anchoring
        self.ids = np.empty(0, dtype=np.int64)
        #: Origin slot ``(lane row, shift)`` per track (:mod:`.lane_reference`; else zeros).
        self.slots = np.empty((0, 2), dtype=np.int64)
        #: Each track's own lateral offset in its lane [m] (:mod:`.lane_reference`; else 0).
        self.bias = np.empty(0)
        #: The slot nearest to each track's estimate after its last step (:mod:`.lane_reference`).
        self.near = np.empty((0, 2), dtype=np.int64)

    def update(self, ids: np.ndarray, z: np.ndarray, direction: np.ndarray | None = None
               ) -> None:
        """Advance every track by one step.

        Args:
            ids: Stable ids ``(k,)`` of the vehicles in view, unique.
            z: Their measured positions ``(k, 2)``; NaN rows are missing measurements.
            direction: +1 or -1 per vehicle ``(k,)``: a new track's prior ``vx`` is
                ``direction * initial_speed`` (-1 for oncoming traffic). Default: all +1.

        Raises:
            ValueError: If ids repeat, shapes disagree or a direction is not +1 or -1.
        """
        ids = np.asarray(ids, dtype=np.int64)
        z = np.asarray(z, dtype=np.float64)
        order = np.argsort(ids, kind="stable")
        ordered = ids[order]
        if z.shape != (len(ids), 2) or np.any(ordered[1:] == ordered[:-1]):
            raise ValueError(f"ids must be unique and z of shape ({len(ids)}, 2); "
                             f"got ids {ids.tolist()} and z {z.shape}")
        sign = np.ones(len(ids)) if direction is None else np.asarray(direction, np.float64)
        if sign.shape != (len(ids),) or not np.all(np.abs(sign) == 1):
            raise ValueError(f"direction must hold +1 or -1 per vehicle ({len(ids)}); "
                             f"got {np.asarray(direction).tolist()}")
        if np.array_equal(self.ids, ids):  # the same vehicles as last step, in the same order
            self.bank.step(z)
            new = np.zeros(len(ids), dtype=bool)
        else:
            # where each track's id sits among the ids in view (sorted search, no Python loop)
            at = np.minimum(np.searchsorted(ordered, self.ids), max(len(ids) - 1, 0))
            keep = ordered[at] == self.ids if len(ids) else np.zeros(len(self.ids), bool)
            if not keep.all():
                self.bank.keep_tracks(keep)
                self.ids, self.slots, at = self.ids[keep], self.slots[keep], at[keep]
                self.bias, self.near = self.bias[keep], self.near[keep]
            # new ids need a first measurement to be born; until then they are not tracked
            known = np.zeros(len(ids), dtype=bool)
            known[order[at]] = True
            new = ~known & ~np.isnan(z).any(axis=1)
            if self.ids.size:
                self.bank.step(z[order[at]])
        if new.any():
            x0 = np.zeros((int(new.sum()), 4))
            x0[:, 0], x0[:, 1], x0[:, 2] = z[new, 0], sign[new] * self.initial_speed, z[new, 1]
            self.bank.add_tracks(x0, self.P0)
            if isinstance(self.anchoring, LaneReference):
                born = self.anchoring.birth(x0)
            else:  # a new track's maneuvers are anchored at its birth
                born = np.zeros((len(x0), 2), dtype=np.int64)
                starts = self.bank.starts.copy()
                starts[-len(x0):] = (x0[:, 0] if self.anchoring is None
                                     else self.anchoring.birth_anchors(x0))[:, None]
                self.bank.set_starts(starts)
            self.ids = np.concatenate([self.ids, ids[new]])
            self.slots = np.concatenate([self.slots, born])
            self.bias = np.concatenate([self.bias, np.zeros(len(born))])
            self.near = np.concatenate([self.near, born])
        if isinstance(self.anchoring, LaneReference):
            self.slots, self.bias, self.near = self.anchoring.apply(
                self.bank, self.slots, int(new.sum()), self.bias, self.near)
        elif self.anchoring is not None:
            self.anchoring.apply(self.bank)
