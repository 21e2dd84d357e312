"""Lane changes read from positions alone, for data that has no intent (recordings).

Per track, from its true road-frame positions ``(s, d)`` on the lane map's grid of sample
steps (a NaN row is a sample not recorded), by these rules:

1. **Slot** of every sample: the nearest lane (or virtual lane beyond an edge) of the lane map
   (:meth:`~behavior_id.core.roads.lane_map.LaneMap.nearest_slot`). A **crossing** is a sample whose
   slot differs from the last recorded sample's: the vehicle's centre has crossed a lane
   boundary. Its direction is the sign of the new slot's centre minus the old one's.
2. **Offset and lateral speed**: ``e = d - c(s)`` from a slot's centre (so a lane that bends
   away from the reference does not look like lateral motion), and its rate ``e'`` by a central
   difference over ``speed_window`` seconds either side (one-sided at the track's ends).
3. **Bounce**: a crossing followed by the crossing back into the first slot within
   ``bounce_within`` seconds: the in-and-out across a line is one ``bounce`` event, not two
   lane changes, from the onset towards the line (rule 4) to the end back in the first slot
   (rule 5).
4. **Onset** of a lane change: the first sample of the run, up to the crossing, over which the
   vehicle moves towards the new lane (``direction * e' > onset_speed`` on the offset from the
   old slot's centre), pauses of up to ``pause`` seconds included while the vehicle is more
   than ``pause_offset`` lane widths towards the line (waiting there for a gap; a move back,
   ``direction * e' < -onset_speed``, ends the run); the
   crossing itself if there is no such run. The search does not reach back past the end of
   the track's previous event. The central difference sees motion up to
   ``speed_window`` early, so the onset is then the first sample of the run's first
   ``2 speed_window`` after which the offset itself moves on faster than ``onset_speed``.
5. **End**: the first sample at or after the crossing that is within ``settle_fraction`` lane
   widths of the new slot's centre, or no longer moving towards it (``direction * e' <=
   onset_speed`` on the offset from the new centre). A track that stops before that has an
   ``unfinished`` event.
6. **Aborted excursion**: outside every event, a run of samples more than
   ``excursion_fraction`` lane widths from its slot's centre, extended to where the offset is
   back within half that: a move towards a boundary that turned back before crossing it.
7. **Labels**: ``lane_change`` (scored); ``bounce``; ``excursion``; ``early`` (an onset less
   than ``warmup`` after the track's first sample); ``unfinished``; and tracks shorter than
   ``min_track`` seconds are ``too_short`` (no events, no straight driving).
8. **Straight driving** (where false alarms are counted): every recorded sample at least
   ``warmup`` after its track's first, outside every event and excursion and the ``grace``
   seconds after its end.

Steps are integer grid indices (time = step * dt); a track's rows must be sorted by step, and
steps missing between them are samples not recorded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import positive_scalar, real_number
from behavior_id.core.roads.lane_map import LaneMap

#: Event labels; only ``lane_change`` events are scored as lane changes.
LABELS = ("lane_change", "bounce", "excursion", "early", "unfinished")
#: Columns of the events table.
EVENT_FIELDS = ("track", "onset", "crossing", "end", "direction", "label")


@dataclass(frozen=True)
class PositionTruthRule:
    """The rule's settings (see the module docstring).

    Attributes:
        speed_window: Half-width of the central difference of the lateral offset [s].
        onset_speed: Lateral speed towards the new lane that counts as moving there [m/s].
        pause: Longest stretch [s] within the move towards the new lane in which it does not
            move on (nor back): a vehicle that waits at the line for a gap.
        pause_offset: A pause counts only this far from the old lane's centre towards the
            new one [lane widths], so that slow drift in the lane does not.
        settle_fraction: Distance from the new lane's centre that ends a lane change [lane
            widths].
        bounce_within: A crossing back within this time makes a bounce [s].
        excursion_fraction: Offset from the lane's centre that makes an excursion [lane
            widths].
        warmup: Time after a track's first sample before onsets and straight driving count
            [s].
        grace: Time after an event's end before straight driving counts again [s].
        min_track: Shorter tracks are ``too_short`` [s].
    """

    speed_window: float = 0.2
    onset_speed: float = 0.1
    pause: float = 2.0
    pause_offset: float = 0.25
    settle_fraction: float = 0.1
    bounce_within: float = 2.0
    excursion_fraction: float = 0.3
    warmup: float = 1.0
    grace: float = 2.0
    min_track: float = 3.0

    def __post_init__(self) -> None:
        for name in ("speed_window", "bounce_within", "min_track", "pause"):
            positive_scalar(name, getattr(self, name))
        for name in ("onset_speed", "warmup", "grace"):
            if real_number(name, getattr(self, name)) < 0:
                raise ValueError(f"{name} must be >= 0; got {getattr(self, name)!r}")
        for name in ("settle_fraction", "excursion_fraction", "pause_offset"):
            if not 0 < real_number(name, getattr(self, name)) < 0.5:
                raise ValueError(f"{name} must be in (0, 0.5); got {getattr(self, name)!r}")


@dataclass(frozen=True)
class PositionTruth:
    """What :func:`position_truth` found.

    Attributes:
        events: Arrays keyed by :data:`EVENT_FIELDS` (steps; ``crossing`` -1 for an
            excursion; ``direction`` +1 left, -1 right; ``label`` one of :data:`LABELS`).
        straight: Mask ``(n,)`` over the input rows: straight driving.
        too_short: Track ids that are too short to score.
    """

    events: dict[str, np.ndarray]
    straight: np.ndarray
    too_short: np.ndarray


def _rate(e: np.ndarray, h: int, dt: float) -> np.ndarray:
    """Central difference of ``e`` over ``h`` samples either side (one-sided at the ends)."""
    n = len(e)
    i = np.arange(n)
    lo, hi = np.maximum(i - h, 0), np.minimum(i + h, n - 1)
    with np.errstate(invalid="ignore"):
        return (e[hi] - e[lo]) / np.where(hi > lo, (hi - lo) * dt, np.nan)


def _fill(series: np.ndarray) -> np.ndarray:
    """Carry the last finite value forward, then the first one backward (for gaps)."""
    out = np.array(series, dtype=np.float64)
    ok = np.isfinite(out)
    if not ok.any():
        return out
    index = np.where(ok, np.arange(len(out)), 0)
    np.maximum.accumulate(index, out=index)
    out = out[index]
    first = int(np.argmax(ok))
    out[:first] = out[first]
    return out


def position_truth(track: np.ndarray, step: np.ndarray, s: np.ndarray, d: np.ndarray,
                   lanes: LaneMap, dt: float, rule: PositionTruthRule | None = None
                   ) -> PositionTruth:
    """Lane-change events and straight driving of every track, from positions.

    Args:
        track: Track id per row ``(n,)``; rows sorted by track, then step.
        step: Grid step per row ``(n,)`` (time = step * dt).
        s, d: True road-frame positions per row ``(n,)`` [m]; NaN where not recorded.
        lanes: The road's lane map.
        dt: Sampling time [s].
        rule: The rule's settings.

    Returns:
        The events, the straight-driving mask over the rows, and the too-short tracks.
    """
    rule = rule or PositionTruthRule()
    dt = positive_scalar("dt", dt)
    track, step = np.asarray(track), np.asarray(step, dtype=np.int64)
    s, d = np.asarray(s, dtype=np.float64), np.asarray(d, dtype=np.float64)
    n = len(step)
    events: dict[str, list] = {name: [] for name in EVENT_FIELDS}
    straight = np.zeros(n, dtype=bool)
    too_short = []
    recorded = np.isfinite(s) & np.isfinite(d)
    row = np.zeros(n, dtype=np.int64)
    shift = np.zeros(n, dtype=np.int64)
    if recorded.any():
        row[recorded], shift[recorded] = lanes.nearest_slot(s[recorded], d[recorded])
    h = max(1, round(rule.speed_window / dt))
    warmup, grace = round(rule.warmup / dt), round(rule.grace / dt)
    bounce = round(rule.bounce_within / dt)
    cuts = np.flatnonzero(track[1:] != track[:-1]) + 1
    for rows in np.split(np.arange(n), cuts):
        if not rows.size:
            continue
        ok = recorded[rows]
        k = step[rows]
        if (k[ok][-1] - k[ok][0]) * dt < rule.min_track if ok.any() else True:
            too_short.append(track[rows[0]])
            continue
        if np.all(np.diff(k) == 1):
            _one_track(track[rows[0]], rows, k, s[rows], d[rows], ok, row[rows], shift[rows],
                       lanes, dt, h, warmup, grace, bounce, rule, events, straight)
            continue
        # steps missing between its rows: the track's whole grid, the missing ones unrecorded
        grid = np.arange(k[0], k[-1] + 1)
        at = k - k[0]
        full = {name: np.full(len(grid), fill) for name, fill in
                (("s", np.nan), ("d", np.nan), ("row", 0), ("shift", 0))}
        full["s"][at], full["d"][at] = s[rows], d[rows]
        full["row"][at], full["shift"][at] = row[rows], shift[rows]
        ok_full = np.zeros(len(grid), dtype=bool)
        ok_full[at] = ok
        mask = np.zeros(len(grid), dtype=bool)
        _one_track(track[rows[0]], np.arange(len(grid)), grid, full["s"], full["d"], ok_full,
                   full["row"], full["shift"], lanes, dt, h, warmup, grace, bounce, rule,
                   events, mask)
        straight[rows] = mask[at]
    return PositionTruth(
        events={name: (np.asarray(values, dtype=object) if name in ("label", "track")
                       else np.asarray(values, dtype=np.int64))
                for name, values in events.items()},
        straight=straight, too_short=np.asarray(too_short, dtype=object))


def _one_track(tid, rows, k, s, d, ok, row, shift, lanes, dt, h, warmup, grace, bounce, rule,
               events, straight) -> None:
    """Events and straight driving of one track (see :func:`position_truth`)."""
    n = len(k)
    s_f = _fill(np.where(ok, s, np.nan))
    slot = np.where(ok, row * 100_000 + shift, -1)
    here = lanes.slot_geometry(s_f, row, shift)
    # crossings: a recorded sample whose slot differs from the last recorded one
    idx = np.flatnonzero(ok)
    differs = slot[idx[1:]] != slot[idx[:-1]]
    change, before = idx[1:][differs], idx[:-1][differs]
    spans = []  # (onset, crossing, end, direction, label), positions within the track
    last_end = -1
    i = 0
    while i < len(change):
        c, b = change[i], before[i]
        old = lanes.slot_geometry(s_f, np.full(n, row[b]), np.full(n, shift[b]))
        new = lanes.slot_geometry(s_f, np.full(n, row[c]), np.full(n, shift[c]))
        direction = 1 if new.centre[c] > old.centre[c] else -1
        onset = _onset(d, old.centre, old.width, ok, direction, c, last_end, h, dt, rule)
        back = change[i + 1] if i + 1 < len(change) else None
        if back is not None and slot[back] == slot[b] and k[back] - k[c] <= bounce:
            # in and out across a line: over once it has settled back in the first slot
            settled = _end(d, old, ok, -direction, back, h, dt, rule)
            end = n - 1 if settled is None else settled
            if i + 2 < len(change):
                end = min(end, change[i + 2] - 1)
            spans.append((onset, c, end, direction, "bounce"))
            last_end, i = end, i + 2
            continue
        end = _end(d, new, ok, direction, c, h, dt, rule)
        label = "lane_change"
        if end is None:  # still on its way when the track stops
            end, label = n - 1, "unfinished"
        if back is not None and end >= back:  # it crosses on before settling: chained
            end, label = back - 1, "lane_change"
        if label == "lane_change" and k[onset] - k[0] < warmup:
            label = "early"
        spans.append((onset, c, end, direction, label))
        last_end, i = end, i + 1
    covered = np.zeros(n, dtype=bool)
    for onset, _, end, _, _ in spans:
        covered[onset:end + 1] = True
    # aborted excursions, outside every event: far from the centre, and back within half that
    offset = np.abs(d - here.centre) / here.width
    far = ok & ~covered & (offset > rule.excursion_fraction)
    near = ~ok | covered | (offset <= 0.5 * rule.excursion_fraction)
    for start in np.flatnonzero(far & ~np.concatenate([[False], far[:-1]])):
        if covered[start]:
            continue
        lo, hi = start, start
        while lo > 0 and not near[lo - 1]:
            lo -= 1
        while hi + 1 < n and not near[hi + 1]:
            hi += 1
        spans.append((lo, -1, hi, 1 if d[start] > here.centre[start] else -1, "excursion"))
        covered[lo:hi + 1] = True
    keep = ok & (k - k[0] >= warmup)
    for onset, _, end, _, _ in spans:
        keep &= ~((k >= k[onset]) & (k <= k[end] + grace))
    straight[rows] = keep
    for onset, crossing, end, direction, label in sorted(spans):
        events["track"].append(tid)
        events["onset"].append(int(k[onset]))
        events["crossing"].append(int(k[crossing]) if crossing >= 0 else -1)
        events["end"].append(int(k[end]))
        events["direction"].append(int(direction))
        events["label"].append(label)


def _onset(d, centre, width, ok, direction, crossing, last_end, h, dt, rule) -> int:
    """The first sample of the run up to ``crossing`` moving towards the new lane."""
    e = _fill(np.where(ok, d - centre, np.nan))
    rate = direction * _rate(e, h, dt)
    towards, back = rate > rule.onset_speed, rate < -rule.onset_speed
    longest = round(rule.pause / dt)
    j, start, paused = crossing - 1, crossing, 0
    while j > last_end and j >= 0 and not back[j]:
        if towards[j]:
            start, paused = j, 0
        elif direction * e[j] > rule.pause_offset * width[j]:
            paused += 1  # waiting at the line: the move goes on unless it lasts too long
            if paused > longest:
                break
        else:
            break
        j -= 1
    if start >= crossing:
        return crossing
    # the central difference sees the motion up to h samples early: the first sample after
    # which the vehicle itself moves on at the onset speed
    step = direction * np.diff(e[start:min(start + 2 * h, crossing) + 1]) / dt
    moving = np.flatnonzero(step > rule.onset_speed)
    return int(start + moving[0]) if moving.size else start


def _end(d, new, ok, direction, crossing, h, dt, rule) -> int | None:
    """The first sample from ``crossing`` settled in, or no longer moving towards, the new lane."""
    e = np.where(ok, d - new.centre, np.nan)
    rate = direction * _rate(_fill(e), h, dt)
    settled = ok & ((np.abs(e) <= rule.settle_fraction * new.width) | (rate <= rule.onset_speed))
    later = np.flatnonzero(settled[crossing:])
    return int(crossing + later[0]) if later.size else None
