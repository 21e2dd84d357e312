"""A road's lanes estimated from recorded positions that carry a lane label per row.

Recorded data without a lane map (NGSIM's raw files, a road-frame CSV with a ``lane`` column)
still say which lane each vehicle is in. From road-frame positions ``(s, d)`` [m] (``s`` along
the road in the direction of travel, ``d`` to the left) and a lane label per row,
:func:`estimate_lanes` gives each label a :class:`~behavior_id.core.roads.lane_map.Lane`:

1. **Binned medians.** Rows are binned along the road into bins ``[k L, (k + 1) L)`` of
   :data:`BIN_LENGTH` ``L = 10 m``, anchored at ``s = 0`` (so two recordings of one road share
   the bins). The lane's centre in bin ``k`` is the median of ``d`` over its rows there, where
   it has at least :data:`MIN_BIN_ROWS` rows (at 10 Hz a car at 14 m/s leaves about 7 samples
   in a 10 m bin; the median ignores the few rows of a vehicle crossing a boundary
   mid-change); a lane that has fewer rows in every bin keeps its fullest bins.
2. **Span.** The lane runs from its first to its last such bin; a bin in between with too few
   rows takes the linear interpolation of its neighbours.
3. **Smoothing.** A centred moving average over :data:`SMOOTHING_BINS` = 3 bins (30 m), see
   :func:`moving_average`: a linear trend passes unchanged and the end bins keep their medians.
   Real lane centres are not straight in a recording's own coordinates (NGSIM I-80: the mean
   offset from a lane's single median centre varies by 0.18-0.28 m, std over 20 m bins), so
   the centre is a function of ``s``; the median of one bin has a standard error of about
   ``1.25 sigma / sqrt(vehicles)`` (``sigma`` about 0.4 m), which the average reduces. On the
   I-80 development file (two halves of its vehicles, each predicting the other's) the
   lateral RMS about the estimated centre is 0.334 m with 10 m bins over 30 m (0.334 m for
   20 m bins unsmoothed, 0.339 m for 20 m bins over 60 m), against 0.408 m about a constant
   median: the centre varies on a scale of a few tens of metres, so more smoothing costs.
4. **Stations** are the bin centres ``(k + 1/2) L``; the :class:`Lane` interpolates linearly.
5. **Width.** Given (one for every lane, or one per lane id); otherwise, at each station, the
   mean of the gaps to the nearest lane centre on the left and on the right among the lanes
   that exist there (the one gap of an edge lane), clipped to
   ``[MIN_WIDTH, MAX_WIDTH]``; a lane without neighbours gets :data:`DEFAULT_WIDTH`.
6. **Ends.** A lane whose first (last) bin lies within :data:`END_TOLERANCE` of the first
   (last) bin of the whole data begins (ends) with the data: ``start = -inf`` (``end = inf``).
   Otherwise it begins at its first bin's lower edge (ends at its last bin's upper edge): an
   on-ramp, an auxiliary lane, a lane that drops.

:func:`estimate_lane_map` puts the lanes on a reference; by default the straight line from the
origin along ``+x``, so that the road frame is the world frame (``s = x``, ``d = y``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from behavior_id.core.argument_checks import finite, float_array
from behavior_id.core.roads.lane_map import Lane, LaneMap
from behavior_id.core.roads.reference_path import ReferencePath

#: Length [m] of the bins along the road in which a lane's centre is the median offset.
BIN_LENGTH = 10.0
#: Bins [-] of the centred moving average applied to the binned medians (odd).
SMOOTHING_BINS = 3
#: Fewest rows of a lane in a bin for its median to count.
MIN_BIN_ROWS = 10
#: How far [m] from the data's first (last) bin a lane's first (last) bin may lie for the lane
#: to begin (end) with the data rather than inside it.
END_TOLERANCE = 30.0
#: Width [m] of a lane without neighbours when no width is given (12 ft, a US freeway lane).
DEFAULT_WIDTH = 3.66
#: Bounds [m] of a width estimated from neighbouring centres.
MIN_WIDTH, MAX_WIDTH = 2.5, 5.5


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of a uniformly sampled profile, ends reflected oddly.

    ``y_i = (1 / w) sum_{|j| <= h} v_{i + j}`` with ``w = 2 h + 1`` samples, where beyond the
    ends ``v_{-k} = 2 v_0 - v_k`` and ``v_{n-1+k} = 2 v_{n-1} - v_{n-1-k}`` (point reflection
    about the end values): a linear profile is returned unchanged, and the end samples keep
    their values.

    Args:
        values: The profile ``(n,)`` or ``(n, m)`` (each column smoothed), n >= 1.
        window: Samples ``w`` of the average; an even number is raised to the next odd one;
            1 (or less) returns a copy.

    Returns:
        The smoothed profile, same shape.
    """
    values = np.asarray(values, dtype=np.float64)
    half = max(int(window), 1) // 2
    n = len(values)
    if half == 0 or n < 2:
        return values.copy()
    half = min(half, n - 1)
    head = 2.0 * values[:1] - values[half:0:-1]
    tail = 2.0 * values[-1:] - values[-2:-half - 2:-1]
    padded = np.concatenate([head, values, tail])
    total = np.cumsum(np.concatenate([np.zeros_like(padded[:1]), padded]), axis=0)
    width = 2 * half + 1
    return (total[width:] - total[:-width]) / width


def _group_medians(key: np.ndarray, value: np.ndarray, groups: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Median of ``value`` and row count per integer ``key`` in ``0 .. groups - 1``.

    One stable sort of the rows by key, then a median per group (lanes times bins, not rows).
    """
    ordered = value[np.argsort(key, kind="stable")]
    count = np.bincount(key, minlength=groups)
    edges = np.concatenate([[0], np.cumsum(count)])
    median = np.full(groups, np.nan)
    for group in np.flatnonzero(count).tolist():
        median[group] = np.median(ordered[edges[group]:edges[group + 1]])
    return median, count


def _neighbour_widths(stations: list[np.ndarray], centres: list[np.ndarray],
                      spans: list[tuple[float, float]]) -> list[np.ndarray]:
    """Width of each lane at its stations from the nearest centres left and right."""
    widths = []
    for j, (s, c) in enumerate(zip(stations, centres, strict=True)):
        left = np.full(len(s), np.inf)
        right = np.full(len(s), np.inf)
        for k, (s_k, c_k) in enumerate(zip(stations, centres, strict=True)):
            if k == j:
                continue
            there = (s >= spans[k][0]) & (s <= spans[k][1])
            gap = np.interp(s, s_k, c_k) - c
            left = np.where(there & (gap > 0), np.minimum(left, gap), left)
            right = np.where(there & (gap < 0), np.minimum(right, -gap), right)
        both = np.isfinite(left) & np.isfinite(right)
        width = np.where(both, 0.5 * (left + right), np.minimum(left, right))
        width = np.where(np.isfinite(width), np.clip(width, MIN_WIDTH, MAX_WIDTH),
                         DEFAULT_WIDTH)
        widths.append(width)
    return widths


def estimate_lanes(s: np.ndarray, d: np.ndarray, lane: np.ndarray, *,
                   widths: float | Mapping[int, float] | None = None,
                   bin_length: float = BIN_LENGTH, smoothing_bins: int = SMOOTHING_BINS,
                   min_bin_rows: int = MIN_BIN_ROWS, direction: int = 1) -> list[Lane]:
    """The lanes of labelled road-frame positions (see the module docstring).

    Args:
        s: Station of each row ``(n,)`` [m] along the road.
        d: Offset of each row ``(n,)`` [m] to the left.
        lane: Lane label of each row ``(n,)`` (integers); every label becomes a lane with
            that id, in ascending order of labels.
        widths: One width [m] for every lane, a width per lane id, or ``None`` (from the
            neighbouring centres).
        bin_length: Bin length ``L`` [m].
        smoothing_bins: Bins of the moving average (1: none).
        min_bin_rows: Fewest rows of a lane in a bin for its median to count.
        direction: The lanes' direction (+1 along the reference, -1 against it).

    Returns:
        One lane per label.

    Raises:
        ValueError: On arrays of unequal length or non-finite positions, no rows, a lane
            label that is not an integer, or a width that is missing or not positive.
    """
    s = finite("s", float_array("s", s, [(-1,)]))
    d = finite("d", float_array("d", d, [s.shape]))
    lane = np.asarray(lane).reshape(-1)
    if lane.shape != s.shape:
        raise ValueError(f"lane must have one label per row ({len(s)}); got {lane.shape}")
    if not len(s):
        raise ValueError("no rows to estimate lanes from")
    if not (np.issubdtype(lane.dtype, np.integer) or (np.issubdtype(lane.dtype, np.floating)
                                                      and np.all(lane == np.round(lane)))):
        raise ValueError(f"lane labels must be integers; got dtype {lane.dtype}")
    if not bin_length > 0:
        raise ValueError(f"bin_length must be > 0; got {bin_length!r}")
    labels, which = np.unique(lane, return_inverse=True)
    labels = labels.astype(np.int64)
    k = np.floor(s / bin_length).astype(np.int64)
    k_first, k_last = int(k.min()), int(k.max())
    bins = k_last - k_first + 1
    median, count = _group_medians(which * bins + (k - k_first), d, len(labels) * bins)
    median, count = median.reshape(len(labels), bins), count.reshape(len(labels), bins)
    stations, centres, spans, ends = [], [], [], []
    for j in range(len(labels)):
        good = np.flatnonzero(count[j] >= min(min_bin_rows, int(count[j].max())))
        inside = np.arange(good[0], good[-1] + 1)
        centre = np.interp(inside, good, median[j, good])
        stations.append((k_first + inside + 0.5) * bin_length)
        centres.append(moving_average(centre, smoothing_bins))
        low, high = (k_first + good[0]) * bin_length, (k_first + good[-1] + 1) * bin_length
        spans.append((low, high))
        near = END_TOLERANCE / bin_length + 1e-9
        ends.append((-np.inf if good[0] <= near else low,
                     np.inf if bins - 1 - good[-1] <= near else high))
    if widths is None:
        lane_widths = _neighbour_widths(stations, centres, spans)
    else:
        lane_widths = []
        for label, st in zip(labels.tolist(), stations, strict=True):
            try:
                w = float(widths[label] if isinstance(widths, Mapping) else widths)
            except KeyError as error:
                raise ValueError(f"lane {label}: no width given") from error
            lane_widths.append(np.full(len(st), w))
    return [Lane(label, st, c, w, direction, start, end)
            for label, st, c, w, (start, end) in zip(labels.tolist(), stations, centres,
                                                    lane_widths, ends, strict=True)]


def straight_reference(s_max: float, heading: int = 1) -> ReferencePath:
    """A straight reference from the origin along ``+x`` (``heading = 1``) or ``-x`` (-1).

    Its road frame is ``(s, d) = (x, y)`` along ``+x`` and ``(-x, -y)`` along ``-x``, before
    its start and beyond its end too (the ends extend straight on). It reaches at least
    ``s_max`` [m] (and 1 m).
    """
    if heading not in (1, -1):
        raise ValueError(f"heading must be +1 or -1; got {heading!r}")
    length = max(float(s_max), 0.0) + 1.0
    return ReferencePath(np.array([[0.0, 0.0], [heading * length, 0.0]]))


def estimate_lane_map(s: np.ndarray, d: np.ndarray, lane: np.ndarray, *,
                      reference: ReferencePath | None = None, name: str = "",
                      **options: object) -> LaneMap:
    """A lane map of labelled road-frame positions (see :func:`estimate_lanes`).

    Args:
        s, d, lane: As for :func:`estimate_lanes`, in the road frame of ``reference``.
        reference: The road's reference (default: :func:`straight_reference` along ``+x``,
            so that ``(s, d)`` are world coordinates).
        name: What the map is.
        **options: ``widths``, ``bin_length``, ``smoothing_bins``, ``min_bin_rows``,
            ``direction`` of :func:`estimate_lanes`.
    """
    lanes = estimate_lanes(s, d, lane, **options)
    if reference is None:
        reference = straight_reference(float(np.max(s)))
    return LaneMap(reference, lanes, name)
