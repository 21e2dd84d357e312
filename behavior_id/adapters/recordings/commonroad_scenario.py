"""CommonRoad scenario files: dynamic obstacles' trajectories on the lanelet network's lanes.

**Trajectories.** Read by ``commonroad-io`` (``CommonRoadFileReader(path).open()``): each
dynamic obstacle is a track (id = obstacle id) whose samples are its initial state and the
states of its trajectory prediction, at ``t = time_step * dt`` [s] with the scenario's ``dt``,
position = the state's ``position`` (the shape's centre). CommonRoad's world frame is
right-handed with metres, ISO 8855 already: positions are taken as they are. The files have
no lane per row.

**Lanes.** The lanelet network becomes a :class:`~behavior_id.core.roads.lane_map.LaneMap` per
driving direction:

1. *Chains.* Lanelets are chained along ``successor`` into lanes (:func:`lanelet_chains`):
   from every lanelet without a predecessor in the network, on into the unclaimed successor
   that turns least; lanelets left over (the second branch of a split) start chains of their
   own. A lane's id is its first lanelet's id; its left and right bounds are its lanelets'
   bounds end to end. Adjacency is not used (it is incomplete in recorded maps): the lanes'
   order follows from their geometry.
2. *Directions.* Chains heading the same way as the longest chain (positive dot product of
   their end-to-end directions) form one road direction, the others the other.
3. *Reference.* Per direction, among the chains at least :data:`MAINLINE_FRACTION` as long as
   its longest, the middle one across the road (by its offset from the longest): its centre
   line, resampled every :data:`SAMPLE_SPACING` and smoothed (below), is the reference.
4. *Lane geometry.* Each chain's left and right bounds, resampled every
   :data:`SAMPLE_SPACING`, are projected into the reference, ``d_l(s)`` and ``d_r(s)`` on
   stations 1 m apart; the lane's centre is ``c = (d_l + d_r) / 2`` and its width
   ``w = d_l - d_r``, both smoothed (below).
5. *Ends.* A lane whose first (last) station lies within :data:`END_TOLERANCE` of the first
   (last) station of its direction's lanes begins (ends) with the map (``start = -inf``,
   ``end = inf``); otherwise it begins (ends) inside it at that station: an on-ramp, an
   auxiliary lane, a branch.

**Smoothing.** Recorded lanelet maps are polylines with vertices about 10 m apart whose
headings wander by one to three degrees from one segment to the next and bend at lanelet
joints; the vehicles (smoothed NGSIM tracks) do not follow those kinks. The reference's points
and the lanes' ``c(s)`` and ``w(s)`` are therefore smoothed by a centred moving average over
:data:`SMOOTHING_LENGTH` = 40 m (:func:`~behavior_id.core.roads.lane_estimation.moving_average`,
ends reflected so that a straight end stays straight), which removes the kinks' steps in a
vehicle's lane-relative lateral position while keeping a gore's or a ramp's bend (scales of
100 m and more). On the 11 US-101 development scenarios (282 lane-keeping tracks) the lane
centre under a vehicle changes its slope by at most 3.7 mm per 0.1 s step within 5 m of a
lanelet joint (6.4 mm anywhere; 61 and 70 mm unsmoothed), far below the vehicles' own
step-to-step lateral changes (about 7 mm on average, NGSIM's smoothing noise); the
per-vehicle lateral std about the lane centre is 0.144 m (median; 0.149 m unsmoothed, 0.155
m smoothed over 80 m). The largest remaining steps at joints (0.1 m) are in the recorded
positions themselves.

**Roads.** An obstacle belongs to the direction whose reference its initial orientation
follows (with one direction, all do). One recording per direction that has obstacles, named
after the file (and, with two directions, the direction's reference lane).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from behavior_id.adapters.recordings.recording_assembly import assemble
from behavior_id.adapters.recordings.table_reading import one_line
from behavior_id.core.roads.lane_estimation import moving_average
from behavior_id.core.roads.lane_map import Lane, LaneMap
from behavior_id.core.roads.reference_path import ReferencePath
from behavior_id.core.tracking.recording import Recording

#: Spacing [m] of the resampled centre lines, bounds and lane stations.
SAMPLE_SPACING = 1.0
#: Length [m] of the moving average over the reference's points and the lanes' profiles.
SMOOTHING_LENGTH = 40.0
#: How near [m] to its direction's first (last) station a lane may begin (end) and still be
#: taken to begin (end) with the map.
END_TOLERANCE = 10.0
#: Chains at least this fraction of the longest one's length may be the reference.
MAINLINE_FRACTION = 0.9


def _resample(points: np.ndarray, spacing: float = SAMPLE_SPACING) -> np.ndarray:
    """A polyline resampled at equal arc-length steps of at most ``spacing``, ends kept."""
    points = np.asarray(points, dtype=np.float64)
    step = np.hypot(*np.diff(points, axis=0).T)
    keep = np.concatenate([[True], step > 1e-9])
    points, step = points[keep], step[step > 1e-9]
    arc = np.concatenate([[0.0], np.cumsum(step)])
    if len(points) < 2:
        return points
    count = max(int(np.ceil(arc[-1] / spacing)), 1) + 1
    at = np.linspace(0.0, arc[-1], count)
    return np.column_stack([np.interp(at, arc, points[:, 0]), np.interp(at, arc, points[:, 1])])


def _joined(polylines: list[np.ndarray]) -> np.ndarray:
    """Polylines end to end, each start that repeats the previous end dropped."""
    parts = [polylines[0]]
    for line in polylines[1:]:
        parts.append(line[1:] if np.allclose(line[0], parts[-1][-1], atol=1e-6) else line)
    return np.concatenate(parts)


def _heading(points: np.ndarray, end: bool) -> np.ndarray:
    """Unit direction of a polyline's last (``end``) or first segment."""
    v = points[-1] - points[-2] if end else points[1] - points[0]
    return v / max(float(np.hypot(*v)), 1e-12)


def lanelet_chains(network: Any) -> list[list[Any]]:
    """The lanelets of a network chained along ``successor`` (see the module docstring)."""
    lanelets = {lanelet.lanelet_id: lanelet for lanelet in network.lanelets}
    used: set[int] = set()
    chains = []

    def chain_from(head: Any) -> list[Any]:
        chain = [head]
        used.add(head.lanelet_id)
        while True:
            here = chain[-1]
            options = [lanelets[i] for i in here.successor if i in lanelets and i not in used]
            if not options:
                return chain
            out = _heading(here.center_vertices, end=True)
            follow = max(options, key=lambda nxt: float(out @ _heading(nxt.center_vertices,
                                                                       end=False)))
            chain.append(follow)
            used.add(follow.lanelet_id)

    heads = sorted(i for i, lanelet in lanelets.items()
                   if not any(p in lanelets for p in lanelet.predecessor))
    for i in heads:
        chains.append(chain_from(lanelets[i]))
    while len(used) < len(lanelets):  # branches, and lanelets on a loop
        rest = sorted(i for i in lanelets if i not in used)
        ready = [i for i in rest if all(p in used or p not in lanelets
                                        for p in lanelets[i].predecessor)]
        chains.append(chain_from(lanelets[(ready or rest)[0]]))
    return chains


def _bounds(chain: list[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A chain's centre line, left and right bounds, end to end."""
    return (_joined([lanelet.center_vertices for lanelet in chain]),
            _joined([lanelet.left_vertices for lanelet in chain]),
            _joined([lanelet.right_vertices for lanelet in chain]))


def _length(points: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T)))


def _smoothed_reference(centre: np.ndarray) -> ReferencePath:
    """The reference: a centre line resampled and smoothed over :data:`SMOOTHING_LENGTH`."""
    points = _resample(centre)
    return ReferencePath(moving_average(points, round(SMOOTHING_LENGTH / SAMPLE_SPACING)))


def _profile(reference: ReferencePath, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Station and offset of a bound's resampled points in the reference, increasing in s."""
    s, d = reference.project(_resample(bound))
    keep = s > np.maximum.accumulate(np.concatenate([[-np.inf], s[:-1]]))
    return s[keep], d[keep]


def _lane(reference: ReferencePath, lane_id: int, left: np.ndarray, right: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stations, smoothed centre and width of a lane from its bounds."""
    s_left, d_left = _profile(reference, left)
    s_right, d_right = _profile(reference, right)
    first, last = max(s_left[0], s_right[0]), min(s_left[-1], s_right[-1])
    if not last > first:
        raise ValueError(f"lanelet chain {lane_id}: its bounds do not overlap along the road")
    s = np.linspace(first, last, max(int(np.ceil((last - first) / SAMPLE_SPACING)), 1) + 1)
    d_l, d_r = np.interp(s, s_left, d_left), np.interp(s, s_right, d_right)
    window = round(SMOOTHING_LENGTH / SAMPLE_SPACING)
    return s, moving_average(0.5 * (d_l + d_r), window), moving_average(d_l - d_r, window)


def lane_maps(network: Any, name: str = "") -> list[LaneMap]:
    """One lane map per driving direction of a CommonRoad lanelet network (module docstring).

    Raises:
        ValueError: If the network has no lanelets or a lane cannot be placed on its
            direction's reference.
    """
    chains = lanelet_chains(network)
    if not chains:
        raise ValueError("the lanelet network has no lanelets")
    geometry = [_bounds(chain) for chain in chains]
    length = np.array([_length(centre) for centre, _, _ in geometry])
    along = np.array([(c[-1] - c[0]) / max(float(np.hypot(*(c[-1] - c[0]))), 1e-12)
                      for c, _, _ in geometry])
    longest = int(np.argmax(length))
    same_way = along @ along[longest] > 0
    groups = [np.flatnonzero(same_way), np.flatnonzero(~same_way)]
    maps = []
    for members in groups:
        if not members.size:
            continue
        top = members[np.argmax(length[members])]
        candidates = [k for k in members if length[k] >= MAINLINE_FRACTION * length[top]]
        rough = ReferencePath(geometry[top][0])
        offset = [float(rough.project(geometry[k][0][len(geometry[k][0]) // 2][None])[1][0])
                  for k in candidates]
        middle = candidates[np.argsort(offset)[len(candidates) // 2]]
        reference = _smoothed_reference(geometry[middle][0])
        profiles = [(int(chains[k][0].lanelet_id),
                     *_lane(reference, chains[k][0].lanelet_id, geometry[k][1], geometry[k][2]))
                    for k in members]
        first = min(p[1][0] for p in profiles)
        last = max(p[1][-1] for p in profiles)
        lanes = [Lane(lane_id, s, c, w, 1,
                      -np.inf if s[0] <= first + END_TOLERANCE else float(s[0]),
                      np.inf if s[-1] >= last - END_TOLERANCE else float(s[-1]))
                 for lane_id, s, c, w in profiles]
        label = (f"{name} (lanes along {chains[middle][0].lanelet_id})" if groups[1].size
                 else name)
        maps.append(LaneMap(reference, lanes, label))
    return maps


def _obstacle_rows(scenario: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Obstacle id, time step, position and initial orientation per sample.

    The samples of a dynamic obstacle are its initial state and its trajectory's states.
    """
    ids, steps, positions, heading = [], [], [], []
    for obstacle in scenario.dynamic_obstacles:
        states = [obstacle.initial_state]
        trajectory = getattr(obstacle.prediction, "trajectory", None)
        if trajectory is not None:
            states += list(trajectory.state_list)
        ids.append(np.full(len(states), obstacle.obstacle_id, dtype=np.int64))
        steps.append(np.array([state.time_step for state in states], dtype=np.float64))
        positions.append(np.array([state.position for state in states], dtype=np.float64))
        heading.append(np.full(len(states), float(getattr(obstacle.initial_state,
                                                          "orientation", np.nan))))
    if not ids:
        return (np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    return (np.concatenate(ids), np.concatenate(steps), np.concatenate(positions).reshape(-1, 2),
            np.concatenate(heading))


def read_commonroad(path: str | Path) -> list[Recording]:
    """A CommonRoad scenario file as one recording per driving direction (module docstring).

    Raises:
        ValueError: One line naming the file: it does not exist, is not a CommonRoad scenario
            ``commonroad-io`` can open, has no dynamic obstacle or no lanelet, or breaks a rule
            of :func:`~behavior_id.core.tracking.recording.check` (the lane map does not cover an
            obstacle, ...).
    """
    path = Path(path)
    name = path.name
    if not path.is_file():
        raise ValueError(f"{name}: no such file ({path})")
    from commonroad.common.file_reader import CommonRoadFileReader

    try:
        scenario, _ = CommonRoadFileReader(str(path)).open()
    except Exception as error:  # lxml, KeyError, AttributeError ...: any unreadable file
        raise ValueError(f"{name}: not a CommonRoad scenario commonroad-io can read "
                         f"({type(error).__name__}: {one_line(error)})") from error
    track, step, xy, orientation = _obstacle_rows(scenario)
    if not len(track):
        raise ValueError(f"{name}: the scenario has no dynamic obstacle")
    try:
        maps = lane_maps(scenario.lanelet_network, name)
    except ValueError as error:
        raise ValueError(f"{name}: {error}") from error
    dt = float(scenario.dt)
    if len(maps) == 1:
        return [assemble(name, track, step * dt, xy, maps[0], dt=dt)]
    # each obstacle to the direction whose reference its initial heading follows
    first = np.flatnonzero(np.concatenate([[True], track[1:] != track[:-1]]))
    last = np.concatenate([first[1:], [len(track)]]) - 1
    moved = xy[last] - xy[first]
    heading = np.where(np.isfinite(orientation[first]), orientation[first],
                       np.arctan2(moved[:, 1], moved[:, 0]))
    follows = []
    for lane_map in maps:
        s, _ = lane_map.reference.project(xy[first])
        follows.append(np.cos(heading - lane_map.reference.heading(np.nan_to_num(s))))
    side = np.repeat(np.argmax(np.column_stack(follows), axis=1), last - first + 1)
    recordings = []
    for k, lane_map in enumerate(maps):
        rows = side == k
        if rows.any():
            recordings.append(assemble(lane_map.name, track[rows], step[rows] * dt, xy[rows],
                                       lane_map, dt=dt))
    return recordings
