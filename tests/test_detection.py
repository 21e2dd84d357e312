"""Detection time and first-argmax time on hand-constructed weight histories."""

from __future__ import annotations

import numpy as np
import pytest

from behavior_id.core.scoring.detection import detection_time, first_argmax_time

TIMES = 10.0 + 0.5 * np.arange(6)  # 10.0, 10.5, ..., 12.5 s
NAN = np.nan

# true model 1: exceeds 0.9 at sample 2 and stays the largest
RISE = np.array([[0.50, 0.30, 0.20],
                 [0.30, 0.60, 0.10],
                 [0.05, 0.92, 0.03],
                 [0.02, 0.97, 0.01],
                 [0.01, 0.98, 0.01],
                 [0.01, 0.98, 0.01]])
# true model 1: crosses at 1, loses the argmax at 2, largest but low at 3, lasting crossing at 4
RELAPSE = np.array([[0.40, 0.30, 0.30],
                    [0.05, 0.93, 0.02],
                    [0.60, 0.30, 0.10],
                    [0.20, 0.70, 0.10],
                    [0.04, 0.95, 0.01],
                    [0.02, 0.97, 0.01]])
# true model 1: largest from sample 1 on, never above 0.9
SHY = np.array([[0.50, 0.40, 0.10],
                [0.30, 0.60, 0.10],
                [0.20, 0.80, 0.00],
                [0.15, 0.85, 0.00],
                [0.12, 0.88, 0.00],
                [0.11, 0.89, 0.00]])
# true model 0: above 0.9 from the start, loses the argmax at the last sample
LATE_LOSS = np.array([[0.95, 0.03, 0.02]] * 5 + [[0.40, 0.50, 0.10]])
# true model 2: never the largest
NEVER = np.array([[0.60, 0.30, 0.10]] * 3 + [[0.30, 0.60, 0.10]] * 3)
# true model 0: tied with model 1 for three samples, then strictly largest
TIED = np.array([[0.45, 0.45, 0.10]] * 3 + [[0.60, 0.30, 0.10]] * 3)


def latency(index: int, onset: float = 0.0) -> float:
    return TIMES[index] - onset


def check(actual, expected):
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("weights", "true", "kwargs", "detect", "argmax"),
    [
        (RISE, 1, {}, latency(2), latency(1)),
        (RELAPSE, 1, {}, latency(4), latency(1)),
        (SHY, 1, {}, NAN, latency(1)),
        (SHY, 1, {"threshold": 0.85}, latency(4), latency(1)),
        (SHY, 1, {"threshold": 0.5}, latency(1), latency(1)),
        (LATE_LOSS, 0, {}, NAN, latency(0)),
        (NEVER, 2, {}, NAN, NAN),
        (NEVER, 1, {"threshold": 0.5}, latency(3), latency(3)),
        (TIED, 0, {"threshold": 0.4}, latency(0), latency(3)),
        (TIED, 1, {"threshold": 0.4}, NAN, NAN),
    ],
)
def test_known_answers(weights, true, kwargs, detect, argmax):
    check(detection_time(TIMES, weights, true, **kwargs), detect)
    rest = {k: v for k, v in kwargs.items() if k != "threshold"}
    check(first_argmax_time(TIMES, weights, true, **rest), argmax)
    assert np.shape(detection_time(TIMES, weights, true, **kwargs)) == ()


def test_threshold_is_strict():
    weights = np.array([[0.9, 0.05, 0.05]] * 6)
    check(detection_time(TIMES, weights, 0, threshold=0.9), NAN)
    check(detection_time(TIMES, weights, 0), NAN)  # default threshold 0.9
    check(detection_time(TIMES, weights, 0, threshold=0.89), latency(0))


def test_detection_needs_the_lasting_crossing():
    # the early crossing at sample 1 is not a detection because the argmax is lost at sample 2
    first = detection_time(TIMES, RELAPSE, 1)
    assert first != latency(1)
    check(first, latency(4))


@pytest.mark.parametrize(
    ("onset", "detect", "argmax"),
    [
        (TIMES[0], latency(2, TIMES[0]), latency(1, TIMES[0])),
        (TIMES[1], 0.5, 0.0),
        (TIMES[0] + 0.2, latency(2, TIMES[0] + 0.2), latency(1, TIMES[0] + 0.2)),
        # crossings before the onset are not counted: the first sample at or after it is
        (TIMES[3] + 0.1, latency(4, TIMES[3] + 0.1), latency(4, TIMES[3] + 0.1)),
        (TIMES[5], 0.0, 0.0),
        (TIMES[5] + 0.1, NAN, NAN),
    ],
)
def test_onset_is_subtracted(onset, detect, argmax):
    check(detection_time(TIMES, RISE, 1, onset=onset), detect)
    check(first_argmax_time(TIMES, RISE, 1, onset=onset), argmax)


@pytest.mark.parametrize(
    ("weights", "true", "onset", "end", "threshold", "detect", "argmax"),
    [
        # the loss at sample 2 is after the end of the window: the crossing at 1 counts
        (RELAPSE, 1, 0.0, TIMES[1], 0.9, latency(1), latency(1)),
        (RELAPSE, 1, 0.0, TIMES[1] + 0.25, 0.9, latency(1), latency(1)),
        # the loss at sample 2 is inside the window and nothing lasting follows inside it
        (RELAPSE, 1, 0.0, TIMES[2], 0.9, NAN, latency(1)),
        (RELAPSE, 1, 0.0, TIMES[3], 0.9, NAN, latency(1)),
        (RELAPSE, 1, 0.0, TIMES[4], 0.9, latency(4), latency(1)),
        (RELAPSE, 1, 0.0, None, 0.9, latency(4), latency(1)),
        (LATE_LOSS, 0, 0.0, TIMES[4], 0.9, latency(0), latency(0)),
        (LATE_LOSS, 0, TIMES[2], TIMES[4], 0.9, 0.0, 0.0),
        # a largest weight after the end is not seen
        (NEVER, 1, 0.0, TIMES[2], 0.5, NAN, NAN),
        (NEVER, 1, TIMES[1], TIMES[3], 0.5, latency(3, TIMES[1]), latency(3, TIMES[1])),
    ],
)
def test_end_limits_the_window(weights, true, onset, end, threshold, detect, argmax):
    check(detection_time(TIMES, weights, true, onset=onset, end=end, threshold=threshold), detect)
    check(first_argmax_time(TIMES, weights, true, onset=onset, end=end), argmax)


def permute_columns(weights: np.ndarray, true: int, new_true: int) -> np.ndarray:
    """Move column ``true`` to ``new_true`` (swap), so the same history has another true index."""
    order = np.arange(weights.shape[-1])
    order[[true, new_true]] = order[[new_true, true]]
    return weights[:, order]


def test_batched_runs_match_single_runs():
    runs = [(RISE, 1), (RELAPSE, 1), (SHY, 1), (LATE_LOSS, 0), (NEVER, 2), (TIED, 0)]
    new_true = [2, 0, 1, 1, 2, 0]
    weights = np.stack([permute_columns(w, t, n) for (w, t), n in zip(runs, new_true, strict=True)])
    true = np.array(new_true)
    onset = np.array([10.0, 10.25, 11.0, 10.0, 10.5, 10.0])
    end = np.array([12.5, 12.5, 12.5, 12.0, np.inf, 12.5])
    for kwargs in ({}, {"onset": onset}, {"onset": onset, "end": end},
                   {"onset": onset, "end": end, "threshold": 0.4}):
        rest = {k: v for k, v in kwargs.items() if k != "threshold"}
        batched = detection_time(TIMES, weights, true, **kwargs)
        batched_argmax = first_argmax_time(TIMES, weights, true, **rest)
        assert batched.shape == (6,)
        for i, (w, t) in enumerate(runs):
            one = {k: (v[i] if isinstance(v, np.ndarray) else v) for k, v in kwargs.items()}
            one_rest = {k: v for k, v in one.items() if k != "threshold"}
            check(batched[i], detection_time(TIMES, w, t, **one))
            check(batched_argmax[i], first_argmax_time(TIMES, w, t, **one_rest))
    # spot-check the answers themselves
    check(detection_time(TIMES, weights, true),
          [latency(2), latency(4), NAN, NAN, NAN, NAN])
    check(detection_time(TIMES, weights, true, onset=onset, end=end),
          [latency(2, 10.0), latency(4, 10.25), NAN, latency(0, 10.0), NAN, NAN])


def test_two_batch_axes():
    weights = np.stack([np.stack([RISE, RELAPSE]), np.stack([SHY, RELAPSE])])  # (2, 2, T, 3)
    onset = np.array([[0.0, 10.5], [10.0, 11.0]])
    check(detection_time(TIMES, weights, 1, onset=onset),
          [[latency(2), latency(4, 10.5)], [NAN, latency(4, 11.0)]])
    check(first_argmax_time(TIMES, weights, 1, onset=onset),
          [[latency(1), latency(1, 10.5)], [latency(1, 10.0), latency(3, 11.0)]])


@pytest.mark.parametrize("threshold", [0.0, 1.0, -0.5, 1.5, float("nan")])
def test_threshold_outside_open_unit_interval_raises(threshold):
    with pytest.raises(ValueError, match=r"threshold must be in \(0, 1\)"):
        detection_time(TIMES, RISE, 1, threshold=threshold)


def test_bad_true_model_and_shapes_raise():
    with pytest.raises(ValueError, match="true_model"):
        detection_time(TIMES, RISE, 3)
    with pytest.raises(ValueError, match="true_model"):
        first_argmax_time(TIMES, RISE, -1)
    with pytest.raises(ValueError, match="weights must have shape"):
        detection_time(TIMES[:-1], RISE, 1)
