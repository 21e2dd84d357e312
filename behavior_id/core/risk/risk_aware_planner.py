"""A rule-based planner on the risk map: the lowest risk, ties broken towards progress.

For each candidate action ``a`` the risk map gives its horizon class (``near_term``,
``long_horizon`` or ``none``) and its worst probability of collision ``p_a`` over the horizon.
The planner keeps the available actions of the least severe class (none < long_horizon <
near_term), then, when that class has a conflict (is not ``none``), those within ``tie`` of the
smallest ``p_a`` among them, and of those takes the first in :data:`PROGRESS` order:
accelerating, keeping the lane, changing lanes, braking.

Actions without a conflict are equally safe (every ``p_a`` below the risk map's ``p_min``), so
progress alone ranks them: ranking them by ``p_a`` too made the ego leave a conflict-free lane
for one whose ``p_a`` was a few hundredths lower, and swing back a step later (a crash trace
on development seeds showed the ego straddling two lanes for seconds, 40-150 lane-index
changes an episode).

A lane change under way (``changing``: +1 to the left, -1 to the right) is finished: the
action that reverses it is not a candidate unless going on (``IDLE``) has a near-term
conflict. Without this commitment the ego aborted a lane change as soon as going on showed a
long-horizon conflict that the abort did not, and started it again a step later.

One lane at a time: while a lane change is under way, a further one in the same direction is
not a candidate, near-term conflict or not. highway-env moves the target a lane further at each
such action, and a crash trace (``highway_dense`` seed 13) showed the ego chaining four of them
across three lanes in about a second, into a vehicle changing lanes towards it.
"""

from __future__ import annotations

import numpy as np

from behavior_id.core.risk.risk_map import ACTIONS
from behavior_id.core.risk.risk_taxonomy import HORIZONS

#: Tie-break order, most progress first.
PROGRESS = ("FASTER", "IDLE", "LANE_LEFT", "LANE_RIGHT", "SLOWER")
#: Severity of each horizon class (index in :data:`HORIZONS`): none 0, long 1, near-term 2.
SEVERITY = np.array([2, 1, 0])
_RANK = np.array([PROGRESS.index(a) for a in ACTIONS])


def choose_action(p_collision: np.ndarray, horizon: np.ndarray, available: np.ndarray,
                  tie: float = 0.01, changing: int = 0, free_by_progress: bool = True) -> int:
    """The planner's action, an index into :data:`ACTIONS`.

    Args:
        p_collision: Worst probability of collision per action ``(5,)``.
        horizon: Horizon class per action ``(5,)``, indices into :data:`HORIZONS`.
        available: 1 where the action is available ``(5,)``; at least one.
        tie: Probabilities within ``tie`` of the least count as equal.
        changing: The ego's lane change under way: +1 to the left, -1 to the right, 0 none.
            Its reversal is a candidate only when ``IDLE`` has a near-term conflict, and a
            second one in its direction never is (unless nothing else is available).
        free_by_progress: Rank conflict-free actions by progress alone (``False``: by
            probability first, as the planner did before its crash traces).

    Raises:
        ValueError: On a wrong shape, a probability outside [0, 1], or no available action.
    """
    p = np.asarray(p_collision, dtype=np.float64)
    h = np.asarray(horizon, dtype=np.int64)
    ok = np.asarray(available).astype(bool)
    n = len(ACTIONS)
    if p.shape != (n,) or h.shape != (n,) or ok.shape != (n,):
        raise ValueError(f"p_collision, horizon and available must have shape ({n},); got "
                         f"{p.shape}, {h.shape}, {ok.shape}")
    if not np.all((p >= 0) & (p <= 1)):
        raise ValueError(f"p_collision must lie in [0, 1]; got {p.tolist()}")
    if not np.all((h >= 0) & (h < len(HORIZONS))) or not ok.any():
        raise ValueError(f"horizon must index {HORIZONS} and some action be available; got "
                         f"{h.tolist()}, {ok.astype(int).tolist()}")
    if changing not in (-1, 0, 1):
        raise ValueError(f"changing must be -1, 0 or +1; got {changing!r}")
    severity = SEVERITY[h]
    idle = ACTIONS.index("IDLE")
    if changing:
        committed = ok.copy()
        committed[ACTIONS.index("LANE_LEFT" if changing > 0 else "LANE_RIGHT")] = False
        if severity[idle] < SEVERITY[HORIZONS.index("near_term")]:
            committed[ACTIONS.index("LANE_RIGHT" if changing > 0 else "LANE_LEFT")] = False
        if committed.any():  # else a lane change was all there was
            ok = committed
    least = severity[ok].min()
    keep = ok & (severity == least)
    if least > 0 or not free_by_progress:  # a conflict everywhere: the least probable
        keep &= p <= p[keep].min() + tie
    candidates = np.flatnonzero(keep)
    return int(candidates[np.argmin(_RANK[candidates])])
