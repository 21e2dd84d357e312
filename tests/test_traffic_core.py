"""Traffic core: bank track management, lane anchoring, tracked bank, noise and metrics."""

from __future__ import annotations

import helpers
import numpy as np
import pytest

from behavior_id.core.filters.imm import IMMBank, transition_matrix
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.motion_model import transition
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.scoring.detection import detection_time
from behavior_id.core.scoring.traffic_metrics import (
    confusion,
    event_detections,
    false_alarms,
    model_of_direction,
)
from behavior_id.core.tracking.lane_anchoring import LaneAnchoring
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.tracking.measurement_noise import MeasurementNoise, NoiseModel
from behavior_id.core.tracking.tracked_bank import TrackedBank
from behavior_id.core.truth.synthetic_truth import simulate

DT = 0.1
WIDTH = 3.7
LENGTH = 100.0
SPEED = 25.0
Q = np.diag([1e-3, 1e-2, 1e-3, 1e-2])
R = 0.05 * np.eye(2)
P0 = np.diag([1.0, 4.0, 0.2, 0.1])
ATOL = 1e-12

STRAIGHT, LEFT, RIGHT = 0, 1, 2


def three_models(start: float = 0.0):
    return helpers.three_models(WIDTH, LENGTH, start)


def random_tracks(rng, n: int, steps: int):
    """Initial states (n, 4), covariances (n, 4, 4), measurements (steps, n, 2)."""
    truth0 = np.column_stack([rng.uniform(0.0, 50.0, n), rng.uniform(20.0, 30.0, n),
                              WIDTH * rng.integers(-1, 2, n), np.zeros(n)])
    models = three_models()
    params = np.stack([models[rng.integers(3)].params for _ in range(n)])
    params[:, 3] = truth0[:, 0] + rng.uniform(0.0, 5.0, n)  # onsets shortly after the start
    truth = simulate(params, truth0, steps, DT)[:, 1:]  # (n, steps, 4)
    z = truth[..., [0, 2]] + rng.normal(0.0, np.sqrt(0.05), (n, steps, 2))
    x0 = truth0 + rng.normal(0.0, [0.5, 0.5, 0.1, 0.05], (n, 4))
    covs = np.stack([helpers.random_spd(rng, 4, 1.0) for _ in range(n)])
    return x0, covs, np.swapaxes(z, 0, 1)


def bank_of(x0, covs, **kwargs) -> MMAEBank:
    return MMAEBank(three_models(), DT, Q, R, x0, covs, **kwargs)


SNAPSHOT_KEYS = ("weights", "log_weights", "x", "P", "model_x", "model_P", "log_likelihood",
                 "nis", "model_params")


def snapshot(bank: MMAEBank, rows=slice(None)) -> dict[str, np.ndarray]:
    return {key: np.array(getattr(bank, key))[rows] for key in SNAPSHOT_KEYS}


def assert_same(got: dict, want: dict, atol: float = ATOL) -> None:
    for key in SNAPSHOT_KEYS:
        np.testing.assert_allclose(got[key], want[key], rtol=0, atol=atol, err_msg=key)


# -- MMAEBank track management -------------------------------------------------------------------


# Regression: add_tracks (np.concatenate with zero-stride broadcasts) and keep_tracks (boolean
# indexing) once left the state in a layout where step's reshape views were copies, so the
# kernels wrote into temporaries. n_first = 0 (an empty bank that grows) caught it.


@pytest.mark.parametrize("n_first", [0, 1, 4])
@pytest.mark.parametrize("shared_P0", [False, True])
def test_add_tracks_before_first_step_equals_bank_built_with_all_tracks(n_first, shared_P0):
    rng = np.random.default_rng(10 + n_first)
    n = 7
    x0, covs, z = random_tracks(rng, n, steps=25)
    if shared_P0:
        covs = np.broadcast_to(covs[0], (n, 4, 4))
    full = bank_of(x0, covs)
    # n_first = 0: the documented empty bank, x0 and P0 for one track and n_tracks=0
    grown = (bank_of(x0[:n_first], covs[:n_first]) if n_first
             else bank_of(np.zeros(4), np.eye(4), n_tracks=0))
    grown.add_tracks(x0[n_first:], covs[0] if shared_P0 else covs[n_first:])
    assert grown.n_tracks == n
    assert_same(snapshot(grown), snapshot(full))
    for zk in z:
        full.step(zk)
        grown.step(zk)
        assert_same(snapshot(grown), snapshot(full))


def test_add_tracks_after_steps_leaves_old_tracks_alone_and_new_tracks_start_fresh():
    rng = np.random.default_rng(1)
    n_old, n_new = 3, 2
    x0, covs, z = random_tracks(rng, n_old + n_new, steps=20)
    bank = bank_of(x0[:n_old], covs[:n_old])
    old = bank_of(x0[:n_old], covs[:n_old])
    for zk in z[:8]:
        bank.step(zk[:n_old])
        old.step(zk[:n_old])
    bank.add_tracks(x0[n_old:], covs[n_old:])
    new = bank_of(x0[n_old:], covs[n_old:])
    assert_same(snapshot(bank, slice(None, n_old)), snapshot(old))
    assert_same(snapshot(bank, slice(n_old, None)), snapshot(new))
    assert np.isnan(bank.log_likelihood[n_old:]).all()
    assert np.isfinite(bank.log_likelihood[:n_old]).all()
    for zk in z[8:]:
        bank.step(zk)
        old.step(zk[:n_old])
        new.step(zk[n_old:])
        assert_same(snapshot(bank, slice(None, n_old)), snapshot(old))
        assert_same(snapshot(bank, slice(n_old, None)), snapshot(new))


def test_keep_tracks_then_step_matches_the_kept_rows_of_a_bank_that_kept_all():
    rng = np.random.default_rng(2)
    n = 7
    x0, covs, z = random_tracks(rng, n, steps=30)
    full, pruned = bank_of(x0, covs), bank_of(x0, covs)
    starts = rng.uniform(-20.0, 20.0, (n, 3))  # distinct anchors per track, to follow the rows
    full.set_starts(starts)
    pruned.set_starts(starts)
    for zk in z[:10]:
        full.step(zk)
        pruned.step(zk)
    keep = np.array([True, False, True, True, False, False, True])
    pruned.keep_tracks(keep)
    assert pruned.n_tracks == keep.sum()
    assert_same(snapshot(pruned), snapshot(full, keep))
    np.testing.assert_array_equal(pruned.starts, starts[keep])
    for zk in z[10:]:
        full.step(zk)
        pruned.step(zk[keep])
        assert_same(snapshot(pruned), snapshot(full, keep))


def test_keep_tracks_on_a_bank_grown_from_empty_then_step_matches_a_fresh_bank():
    # the TrackedBank life cycle: an empty bank, tracks added with a shared P0, one dropped
    rng = np.random.default_rng(12)
    x0, _, z = random_tracks(rng, 3, steps=6)
    keep = np.array([True, False, True])
    grown = bank_of(np.empty((0, 4)), np.eye(4), n_tracks=0)
    grown.add_tracks(x0, np.eye(4))
    grown.keep_tracks(keep)
    fresh = bank_of(x0[keep], np.eye(4))
    for zk in z:
        grown.step(zk[keep])
        fresh.step(zk[keep])
        assert_same(snapshot(grown), snapshot(fresh))


def test_empty_bank_steps_and_grows():
    bank = bank_of(np.zeros(4), np.eye(4), n_tracks=0)
    assert bank.n_tracks == 0
    bank.step(np.empty((0, 2)))
    assert bank.weights.shape == (0, 3)
    assert bank.x.shape == (0, 4)
    assert bank.P.shape == (0, 4, 4)
    assert bank.starts.shape == (0, 3)
    with pytest.raises(ValueError, match="z"):
        bank.step(np.zeros((1, 2)))
    bank.add_tracks(np.array([[0.0, SPEED, 0.0, 0.0]]), np.eye(4))
    bank.step(np.array([[SPEED * DT, 0.0]]))
    assert bank.n_tracks == 1
    np.testing.assert_allclose(bank.weights.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    bank.keep_tracks(np.zeros(1, dtype=bool))
    bank.step(np.empty((0, 2)))
    assert bank.n_tracks == 0
    assert bank.log_likelihood.shape == (0, 3)


def test_add_tracks_with_no_tracks_and_a_shared_covariance_is_a_no_op():
    bank = bank_of(np.zeros((2, 4)), np.eye(4))
    before = snapshot(bank)
    bank.add_tracks(np.empty((0, 4)), np.eye(4))
    assert_same(snapshot(bank), before, atol=0)




def test_add_tracks_with_no_tracks_and_per_track_covariances_is_a_no_op():
    bank = bank_of(np.zeros((2, 4)), np.eye(4))
    before = snapshot(bank)
    bank.add_tracks(np.empty((0, 4)), np.empty((0, 4, 4)))
    assert_same(snapshot(bank), before, atol=0)


def test_a_bank_of_zero_per_track_states_is_empty():
    bank = bank_of(np.empty((0, 4)), np.empty((0, 4, 4)))
    assert bank.n_tracks == 0


@pytest.mark.parametrize(("x0", "covs", "name"), [
    (np.zeros(4), np.eye(4), "x0"),
    (np.zeros((2, 3)), np.eye(4), "x0"),
    (np.zeros((2, 4, 1)), np.eye(4), "x0"),
    (np.array([[0.0, 1.0, np.nan, 0.0]]), np.eye(4), "x0"),
    (np.array([[0.0, 1.0, np.inf, 0.0]]), np.eye(4), "x0"),
    (np.zeros((2, 4)), np.eye(3), "P0"),
    (np.zeros((2, 4)), np.stack([np.eye(4)] * 3), "P0"),
    (np.zeros((2, 4)), -np.eye(4), "P0"),
    (np.zeros((2, 4)), np.triu(np.ones((4, 4))), "P0"),
])
def test_add_tracks_rejects_bad_input_and_leaves_the_bank_unchanged(x0, covs, name):
    bank = bank_of(np.zeros((2, 4)), np.eye(4))
    before = snapshot(bank)
    with pytest.raises(ValueError, match=rf"^{name} "):
        bank.add_tracks(x0, covs)
    assert bank.n_tracks == 2
    assert_same(snapshot(bank), before, atol=0)


@pytest.mark.parametrize("keep", [np.array([1, 0, 1]), np.array([1.0, 0.0, 1.0]),
                                  np.array([True, False]), np.array([[True, False, True]])])
def test_keep_tracks_rejects_a_mask_that_is_not_boolean_of_length_n(keep):
    bank = bank_of(np.zeros((3, 4)), np.eye(4))
    with pytest.raises(ValueError, match="keep"):
        bank.keep_tracks(keep)
    assert bank.n_tracks == 3


@pytest.mark.parametrize("starts", [np.zeros((2, 3)), np.zeros((3, 2)), np.zeros(9),
                                    np.array([[0.0, np.nan, 0.0]] * 3),
                                    np.array([[0.0, 0.0, np.inf]] * 3)])
def test_set_starts_rejects_a_wrong_shape_or_non_finite_value(starts):
    bank = bank_of(np.zeros((3, 4)), np.eye(4))
    before = bank.starts.copy()
    with pytest.raises(ValueError, match="starts"):
        bank.set_starts(starts)
    np.testing.assert_array_equal(bank.starts, before)


@pytest.mark.parametrize("weights", [[[0.5, 0.3, 0.1]] * 2, [[0.5, 0.3, 0.3]] * 2,
                                     [[0.7, 0.2, 0.1], [0.7, 0.2, 0.2]]])
def test_set_log_weights_rejects_rows_not_summing_to_one(weights):
    bank = bank_of(np.zeros((2, 4)), np.eye(4))
    with pytest.raises(ValueError, match="log_w"):
        bank.set_log_weights(np.log(weights))
    np.testing.assert_allclose(bank.weights, 1.0 / 3.0, rtol=1e-15)


@pytest.mark.parametrize("log_w", [np.full((2, 3), np.nan), np.log(np.full((2, 2), 0.5)),
                                   np.log(np.full((3, 3), 1.0 / 3.0))])
def test_set_log_weights_rejects_nan_or_a_wrong_shape(log_w):
    bank = bank_of(np.zeros((2, 4)), np.eye(4))
    with pytest.raises(ValueError, match="log_w"):
        bank.set_log_weights(log_w)


def test_set_log_weights_replaces_the_weights_and_the_mixture():
    rng = np.random.default_rng(3)
    x0, covs, z = random_tracks(rng, 2, steps=5)
    bank = bank_of(x0, covs)
    for zk in z:
        bank.step(zk)
    weights = np.array([[0.7, 0.2, 0.1], [0.05, 0.05, 0.9]])
    bank.set_log_weights(np.log(weights))
    np.testing.assert_allclose(bank.weights, weights, rtol=1e-14)
    mixed = np.einsum("nm,nmi->ni", weights, bank.model_x)
    np.testing.assert_allclose(bank.x, mixed, rtol=0, atol=1e-10)


def test_set_starts_moves_the_lane_change_prediction_only():
    x0 = np.array([[0.0, 20.0, 0.0, 0.0], [30.0, 22.0, WIDTH, 0.0]])
    plain, moved = bank_of(x0, np.eye(4)), bank_of(x0, np.eye(4))
    starts = moved.starts.copy()
    starts[0, LEFT] = -LENGTH / 2  # track 0's left maneuver is now half done
    starts[0, STRAIGHT] = 123.0  # unused by constant velocity
    moved.set_starts(starts)
    np.testing.assert_array_equal(moved.starts, starts)
    np.testing.assert_array_equal(plain.starts, np.zeros((2, 3)))
    with pytest.raises(ValueError):
        moved.starts[0, 0] = 1.0  # a read-only view
    no_measurement = np.full((2, 2), np.nan)
    plain.step(no_measurement)
    moved.step(no_measurement)
    # with no measurement the model states are the models' predictions
    for bank in (plain, moved):
        for i in range(2):
            for j in range(3):
                np.testing.assert_allclose(bank.model_x[i, j],
                                           transition(x0[i], bank.model_params[i, j], DT),
                                           rtol=0, atol=ATOL)
    # the left model of track 0 changed (vy = w pi vx / (2L) sin(...) near its peak) ...
    vy_peak = WIDTH * np.pi * 20.0 / (2 * LENGTH)
    assert moved.model_x[0, LEFT, 3] > 0.9 * vy_peak
    assert plain.model_x[0, LEFT, 3] < 0.1 * vy_peak
    # ... and nothing else did
    same = np.ones((2, 3), dtype=bool)
    same[0, LEFT] = False
    np.testing.assert_array_equal(moved.model_x[same], plain.model_x[same])
    np.testing.assert_array_equal(moved.model_P[same], plain.model_P[same])
    # a measurement now favours the anchored maneuver differently
    z = np.array([[4.0, 0.3], [34.4, WIDTH]])
    plain.step(z)
    moved.step(z)
    assert abs(moved.weights[0, LEFT] - plain.weights[0, LEFT]) > 1e-3
    np.testing.assert_allclose(moved.weights[1], plain.weights[1], rtol=0, atol=ATOL)


# -- LaneAnchoring.update ------------------------------------------------------------------------


def anchoring_inputs(x, y, weights, starts, y_var=0.0, models=None):
    """params (n, M, 4), x (n, 4), P (n, 4, 4) and log_w (n, M) for LaneAnchoring.update."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n = len(x)
    base = np.stack([m.params for m in (models or three_models())])
    params = np.broadcast_to(base, (n, *base.shape)).copy()
    params[:, :, 3] = np.broadcast_to(np.asarray(starts, dtype=float), params.shape[:2])
    state = np.column_stack([x, np.full(n, SPEED), y, np.zeros(n)])
    P = np.broadcast_to(np.diag([1.0, 1.0, 0.0, 0.1]), (n, 4, 4)).copy()
    P[:, 2, 2] = y_var
    log_w = np.log(np.broadcast_to(np.asarray(weights, dtype=float), params.shape[:2]))
    return params, state, P, log_w


def phase_start(x, d, width=WIDTH, length=LENGTH):
    """Start at which the sinusoid has moved d: x - (L/pi) arccos(1 - 2 d / w)."""
    return x - length / np.pi * np.arccos(1.0 - 2.0 * np.asarray(d) / width)


def sinusoid(dx, width=WIDTH, length=LENGTH):
    return width / 2 * (1.0 - np.cos(np.pi * dx / length))


DORMANT = [0.9, 0.05, 0.05]


def test_dormant_hypotheses_are_anchored_at_the_phase_of_the_displacement():
    d = np.array([0.3, 1.0, 1.8, 0.0, 1.2])
    lanes = np.array([0, 1, -2, 3, -1])
    x = np.array([10.0, 250.0, -40.0, 0.0, 1234.5])
    y = lanes * WIDTH + d  # displaced d to the left of lane centres
    params, state, P, log_w = anchoring_inputs(x, y, DORMANT, x[:, None] - 5.0)
    starts, new_log_w = LaneAnchoring(WIDTH).update(params, state, P, log_w)
    np.testing.assert_allclose(starts[:, LEFT], phase_start(x, d), rtol=0, atol=ATOL)
    np.testing.assert_allclose(sinusoid(x - starts[:, LEFT]), d, rtol=0, atol=ATOL)
    np.testing.assert_array_equal(starts[:, RIGHT], x)  # d clipped to 0: starts now
    np.testing.assert_array_equal(starts[:, STRAIGHT], x - 5.0)  # constant velocity untouched
    np.testing.assert_allclose(new_log_w, log_w, rtol=0, atol=1e-15)


def test_dormant_right_hypothesis_follows_a_displacement_to_the_right():
    d = np.array([0.5, 1.5])
    x = np.array([40.0, 80.0])
    y = np.array([0.0, 2 * WIDTH]) - d
    params, state, P, log_w = anchoring_inputs(x, y, DORMANT, x[:, None] - 5.0)
    starts, _ = LaneAnchoring(WIDTH).update(params, state, P, log_w)
    np.testing.assert_allclose(starts[:, RIGHT], phase_start(x, d), rtol=0, atol=ATOL)
    np.testing.assert_allclose(sinusoid(x - starts[:, RIGHT]), d, rtol=0, atol=ATOL)
    np.testing.assert_array_equal(starts[:, LEFT], x)


def test_non_dormant_hypotheses_keep_their_start():
    x, y = np.array([10.0, 20.0]), np.array([1.0, 1.0])
    old = np.array([[0.0, -3.0, -4.0], [0.0, 7.0, 2.0]])
    weights = np.array([[0.3, 0.5, 0.2], [0.6, 0.11, 0.29]])
    params, state, P, log_w = anchoring_inputs(x, y, weights, old)
    starts, new_log_w = LaneAnchoring(WIDTH, dormant_weight=0.1).update(params, state, P, log_w)
    np.testing.assert_array_equal(starts, old)
    np.testing.assert_allclose(new_log_w, log_w, rtol=0, atol=1e-15)
    # just below the dormant weight the hypothesis follows the vehicle again
    weights[1] = [0.6, 0.09, 0.31]
    params, state, P, log_w = anchoring_inputs(x, y, weights, old)
    starts, _ = LaneAnchoring(WIDTH, dormant_weight=0.1).update(params, state, P, log_w)
    np.testing.assert_allclose(starts[1, LEFT], phase_start(20.0, 1.0), rtol=0, atol=ATOL)
    np.testing.assert_array_equal(starts[0], old[0])
    np.testing.assert_array_equal(starts[1, [STRAIGHT, RIGHT]], old[1, [STRAIGHT, RIGHT]])


def test_a_finished_hypothesis_hands_its_weight_to_straight():
    restart = 1e-3
    x = np.array([500.0, 500.0, 500.0, 500.0])
    y = np.array([0.4, 0.4, 0.4, 0.4])
    old = np.array([[0.0, 500.0 - LENGTH - 1.0, 495.0],  # left finished
                    [0.0, 500.0 - LENGTH - 1.0, 500.0 - LENGTH - 0.5],  # both finished
                    [0.0, 500.0 - LENGTH, 495.0],  # exactly at the end: not finished
                    [0.0, 500.0 - LENGTH - 1.0, 495.0]])  # finished, below restart_weight
    weights = np.array([[0.3, 0.6, 0.1], [0.2, 0.5, 0.3], [0.3, 0.6, 0.1],
                        [0.9, 1e-4, 0.1 - 1e-4]])
    params, state, P, log_w = anchoring_inputs(x, y, weights, old)
    anchoring = LaneAnchoring(WIDTH, dormant_weight=0.05, restart_weight=restart)
    starts, new_log_w = anchoring.update(params, state, P, log_w)
    new = np.exp(new_log_w)
    np.testing.assert_allclose(new.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(new[0], [0.3 + 0.6 - restart, restart, 0.1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(new[1], [0.2 + 0.5 + 0.3 - 2 * restart, restart, restart],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(new[2:], weights[2:], rtol=0, atol=1e-12)
    # finished hypotheses are re-anchored at the phase of the displacement
    np.testing.assert_allclose(starts[[0, 1, 3], LEFT], phase_start(500.0, 0.4), atol=ATOL)
    assert starts[1, RIGHT] == 500.0
    assert starts[0, RIGHT] == 495.0
    np.testing.assert_array_equal(starts[2], old[2])


def test_a_finished_hypothesis_is_re_anchored_even_when_it_keeps_more_than_dormant_weight():
    x, y = np.array([300.0]), np.array([0.9])
    old = np.array([[0.0, 300.0 - LENGTH - 2.0, 295.0]])
    params, state, P, log_w = anchoring_inputs(x, y, [0.2, 0.7, 0.1], old)
    anchoring = LaneAnchoring(WIDTH, dormant_weight=0.01, restart_weight=0.05)
    starts, new_log_w = anchoring.update(params, state, P, log_w)
    np.testing.assert_allclose(np.exp(new_log_w[0]), [0.85, 0.05, 0.1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(starts[0, LEFT], phase_start(300.0, 0.9), rtol=0, atol=ATOL)
    assert starts[0, RIGHT] == 295.0  # not finished, not dormant


def test_finished_hand_back_finds_straight_in_any_model_order():
    models = three_models()
    order = [LEFT, RIGHT, STRAIGHT]
    x, y = np.array([500.0]), np.array([0.0])
    old = np.array([0.0, 500.0 - LENGTH - 1.0, 495.0])
    weights = np.array([0.3, 0.6, 0.1])
    p1, s1, c1, w1 = anchoring_inputs(x, y, weights, old)
    p2, s2, c2, w2 = anchoring_inputs(x, y, weights[order], old[order],
                                      models=[models[j] for j in order])
    anchoring = LaneAnchoring(WIDTH, dormant_weight=0.05)
    starts1, log_w1 = anchoring.update(p1, s1, c1, w1)
    starts2, log_w2 = anchoring.update(p2, s2, c2, w2)
    np.testing.assert_allclose(log_w2, log_w1[:, order], rtol=0, atol=1e-14)
    np.testing.assert_allclose(starts2, starts1[:, order], rtol=0, atol=ATOL)


@pytest.mark.parametrize("margin", [0.0, 1.0, 2.0, 3.5])
def test_noise_margin_discounts_standard_deviations_of_the_lateral_estimate(margin):
    s = 0.2
    d = np.array([1.0, 0.3, 1.6])
    x = np.array([100.0, 200.0, 300.0])
    params, state, P, log_w = anchoring_inputs(x, WIDTH + d, DORMANT, x[:, None], y_var=s**2)
    starts, _ = LaneAnchoring(WIDTH, noise_margin=margin).update(params, state, P, log_w)
    used = np.maximum(d - margin * s, 0.0)
    np.testing.assert_allclose(starts[:, LEFT], phase_start(x, used), rtol=0, atol=1e-10)
    np.testing.assert_allclose(sinusoid(x - starts[:, LEFT]), used, rtol=0, atol=1e-10)


@pytest.mark.parametrize("kwargs", [
    {"dormant_weight": 0.0}, {"dormant_weight": 1.0}, {"dormant_weight": -0.1},
    {"dormant_weight": 1.5}, {"dormant_weight": float("nan")},
    {"restart_weight": 0.0}, {"restart_weight": 1.0},
    {"noise_margin": -0.1}, {"noise_margin": float("inf")},
    {"lane_width": 0.0}, {"lane_width": -WIDTH}, {"lane_width": float("nan")},
])
def test_lane_anchoring_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        LaneAnchoring(**{"lane_width": WIDTH, **kwargs})


def test_lane_anchoring_accepts_its_boundaries():
    anchoring = LaneAnchoring(WIDTH, dormant_weight=0.999, restart_weight=1e-9, noise_margin=0)
    assert anchoring.noise_margin == 0


def test_apply_writes_update_into_the_bank_and_skips_an_empty_bank():
    rng = np.random.default_rng(4)
    x0, covs, z = random_tracks(rng, 3, steps=10)
    bank = bank_of(x0, covs)
    for zk in z:
        bank.step(zk)
    bank.set_log_weights(np.log(np.array([DORMANT] * 3)))
    anchoring = LaneAnchoring(WIDTH, noise_margin=0.5)
    starts, log_w = anchoring.update(bank.model_params, bank.x, bank.P, bank.log_weights)
    anchoring.apply(bank)
    np.testing.assert_array_equal(bank.starts, starts)
    np.testing.assert_allclose(bank.log_weights, log_w, rtol=0, atol=1e-15)
    empty = bank_of(np.zeros(4), np.eye(4), n_tracks=0)
    anchoring.apply(empty)
    assert empty.n_tracks == 0


def test_update_keeps_tiny_log_weights_finite():
    x, y = np.array([50.0]), np.array([0.0])
    params, state, P, _ = anchoring_inputs(x, y, DORMANT, [[0.0, 45.0, 45.0]])
    log_w = np.array([[0.0, -800.0, -900.0]])  # weights 1, e^-800, e^-900: sum to one
    _, new_log_w = LaneAnchoring(WIDTH).update(params, state, P, log_w)
    np.testing.assert_allclose(new_log_w, log_w, rtol=0, atol=1e-12)


# -- TrackedBank ---------------------------------------------------------------------------------


def tracked(anchoring=None) -> TrackedBank:
    return TrackedBank(three_models(), DT, Q, R, P0, SPEED, anchoring=anchoring)


def row_of(tb: TrackedBank, vid: int) -> int:
    (rows,) = np.flatnonzero(tb.ids == vid)
    return int(rows)


def test_new_ids_are_born_at_their_first_measurement_and_gone_ids_are_dropped():
    tb = tracked()
    tb.update(np.array([5, 7]), np.array([[10.0, 0.2], [30.0, 3.9]]))
    np.testing.assert_array_equal(tb.ids, [5, 7])
    assert tb.bank.n_tracks == 2
    want = np.array([[10.0, SPEED, 0.2, 0.0], [30.0, SPEED, 3.9, 0.0]])
    np.testing.assert_array_equal(tb.bank.model_x, np.broadcast_to(want[:, None], (2, 3, 4)))
    np.testing.assert_array_equal(tb.bank.model_P, np.broadcast_to(P0, (2, 3, 4, 4)))
    np.testing.assert_allclose(tb.bank.weights, 1.0 / 3.0, rtol=1e-15)
    np.testing.assert_array_equal(tb.bank.starts, [[10.0] * 3, [30.0] * 3])

    tb.update(np.array([9, 7]), np.array([[50.0, -3.6], [32.6, 3.8]]))
    np.testing.assert_array_equal(tb.ids, [7, 9])
    assert tb.bank.n_tracks == 2
    np.testing.assert_array_equal(tb.bank.model_x[1], np.broadcast_to(
        [50.0, SPEED, -3.6, 0.0], (3, 4)))
    # track 7 went on as in a bank of its own
    ref = MMAEBank(three_models(), DT, Q, R, want[1:], P0)
    ref.set_starts(np.full((1, 3), 30.0))
    ref.step(np.array([[32.6, 3.8]]))
    np.testing.assert_allclose(tb.bank.model_x[0], ref.model_x[0], rtol=0, atol=ATOL)
    np.testing.assert_allclose(tb.bank.log_weights[0], ref.log_weights[0], rtol=0, atol=ATOL)

    tb.update(np.array([], dtype=np.int64), np.empty((0, 2)))
    assert tb.ids.size == 0
    assert tb.bank.n_tracks == 0


def test_oncoming_tracks_are_born_driving_the_other_way():
    tb = tracked()
    tb.update(np.array([1, 2]), np.array([[10.0, 0.0], [90.0, 4.0]]), np.array([1, -1]))
    np.testing.assert_array_equal(tb.bank.model_x[:, 0, 1], [SPEED, -SPEED])
    with pytest.raises(ValueError, match=r"direction must hold \+1 or -1 per vehicle \(2\); "
                                         r"got \[1, 0\]"):
        tb.update(np.array([1, 2]), np.array([[12.0, 0.0], [88.0, 4.0]]), np.array([1, 0]))


def test_an_id_seen_without_a_measurement_is_born_at_its_first_finite_one():
    tb = tracked()
    tb.update(np.array([3]), np.array([[np.nan, np.nan]]))
    assert tb.ids.size == 0
    assert tb.bank.n_tracks == 0
    tb.update(np.array([3, 4]), np.array([[np.nan, np.nan], [1.0, 2.0]]))
    np.testing.assert_array_equal(tb.ids, [4])
    tb.update(np.array([3, 4]), np.array([[5.0, 0.1], [3.5, 2.0]]))
    np.testing.assert_array_equal(tb.ids, [4, 3])
    np.testing.assert_array_equal(tb.bank.model_x[1], np.broadcast_to([5.0, SPEED, 0.1, 0.0],
                                                                      (3, 4)))
    np.testing.assert_array_equal(tb.bank.starts[1], [5.0] * 3)
    # a tracked id with a missing measurement is predicted, not dropped
    tb.update(np.array([3, 4]), np.array([[np.nan, np.nan], [6.0, 2.0]]))
    np.testing.assert_array_equal(tb.ids, [4, 3])
    np.testing.assert_allclose(tb.bank.model_x[1, STRAIGHT, 0], 5.0 + SPEED * DT, atol=ATOL)


@pytest.mark.parametrize(("ids", "z"), [
    (np.array([1, 1]), np.zeros((2, 2))),
    (np.array([1, 2, 1]), np.zeros((3, 2))),
    (np.array([1, 2]), np.zeros((3, 2))),
    (np.array([1, 2]), np.zeros((2, 3))),
])
def test_tracked_bank_rejects_repeated_ids_or_mismatched_measurements(ids, z):
    tb = tracked()
    tb.update(np.array([1]), np.array([[0.0, 0.0]]))
    with pytest.raises(ValueError, match="unique"):
        tb.update(ids, z)
    np.testing.assert_array_equal(tb.ids, [1])


def traffic_frames(rng, steps: int = 40, pool: int = 8, departures: bool = True):
    """Frames (ids, z) of vehicles entering (and leaving) view, with missing measurements."""
    x0 = np.column_stack([rng.uniform(0, 200, pool), rng.uniform(20, 30, pool),
                          WIDTH * rng.integers(-1, 2, pool) + rng.normal(0, 0.3, pool),
                          np.zeros(pool)])
    models = three_models()
    params = np.stack([models[rng.integers(3)].params for _ in range(pool)])
    params[:, 3] = x0[:, 0] + rng.uniform(0, 20, pool)
    truth = simulate(params, x0, steps, DT)[:, 1:, [0, 2]]  # (pool, steps, 2)
    enter = rng.integers(0, steps // 2, pool)
    enter[:3] = 0  # several vehicles from the start
    leave = enter + rng.integers(steps // 4, steps, pool) if departures else np.full(pool, steps)
    frames = []
    for k in range(steps):
        ids = np.flatnonzero((enter <= k) & (k < leave))
        z = truth[ids, k] + rng.normal(0.0, 0.2, (len(ids), 2))
        if k:
            z[rng.random(len(ids)) < 0.1] = np.nan
        frames.append((ids.astype(np.int64), z))
    return frames


def check_tracks(frames, anchoring, rng) -> int:
    """Feed frames in order and shuffled; every id must match a bank of its own. Returns the
    largest number of vehicles in view at once."""
    ordered, shuffled = tracked(anchoring), tracked(anchoring)
    own: dict[int, MMAEBank] = {}
    crowd = 0
    for ids, z in frames:
        perm = rng.permutation(len(ids))
        ordered.update(ids, z)
        shuffled.update(ids[perm], z[perm])
        for vid, zi in zip(ids.tolist(), z, strict=True):
            if vid in own:
                own[vid].step(zi[None])
            elif np.isfinite(zi).all():
                own[vid] = MMAEBank(three_models(), DT, Q, R, [zi[0], SPEED, zi[1], 0.0], P0)
                own[vid].set_starts(np.full((1, 3), zi[0]))
            else:
                continue
            if anchoring is not None:
                anchoring.apply(own[vid])
        for gone in set(own) - set(ids.tolist()):
            del own[gone]
        assert sorted(ordered.ids.tolist()) == sorted(shuffled.ids.tolist()) == sorted(own)
        for vid, ref in own.items():
            for tb in (ordered, shuffled):
                i = row_of(tb, vid)
                np.testing.assert_allclose(tb.bank.weights[i], ref.weights[0], rtol=0, atol=ATOL)
                np.testing.assert_allclose(tb.bank.model_x[i], ref.model_x[0], rtol=0,
                                           atol=1e-10)
                np.testing.assert_allclose(tb.bank.model_P[i], ref.model_P[0], rtol=0,
                                           atol=1e-10)
                np.testing.assert_allclose(tb.bank.starts[i], ref.starts[0], rtol=0, atol=1e-10)
        crowd = max(crowd, len(own))
    return crowd


ANCHORINGS = [None, LaneAnchoring(WIDTH, dormant_weight=0.2)]


@pytest.mark.parametrize("anchoring", ANCHORINGS)
def test_order_of_ids_does_not_change_per_id_results(anchoring):
    # vehicles enter over time but none leaves: departures are in the test below
    rng = np.random.default_rng(5)
    assert check_tracks(traffic_frames(rng, departures=False), anchoring, rng) >= 5


@pytest.mark.parametrize("anchoring", ANCHORINGS)
def test_tracks_match_banks_of_their_own_while_vehicles_come_and_go(anchoring):
    rng = np.random.default_rng(5)
    assert check_tracks(traffic_frames(rng), anchoring, rng) >= 3


def test_without_anchoring_lane_change_starts_stay_at_the_first_measured_x():
    rng = np.random.default_rng(6)
    frames = traffic_frames(rng)
    tb = tracked()
    birth: dict[int, float] = {}
    for ids, z in frames:
        for vid, zi in zip(ids.tolist(), z, strict=True):
            if vid not in birth and np.isfinite(zi).all():
                birth[vid] = zi[0]
        tb.update(ids, z)
        want = np.array([birth[vid] for vid in tb.ids.tolist()])
        np.testing.assert_array_equal(tb.bank.starts, np.broadcast_to(want[:, None],
                                                                      (len(want), 3)))
    assert len(birth) >= 5


def test_with_anchoring_a_dormant_new_track_is_anchored_at_birth():
    # uniform weights 1/3 lie below a dormant weight of 0.5, so the birth step re-anchors
    tb = tracked(LaneAnchoring(WIDTH, dormant_weight=0.5, noise_margin=0.0))
    tb.update(np.array([1]), np.array([[100.0, 1.0]]))
    np.testing.assert_allclose(tb.bank.starts[0, LEFT], phase_start(100.0, 1.0), atol=ATOL)
    assert tb.bank.starts[0, RIGHT] == pytest.approx(100.0, abs=1e-12)


# -- MeasurementNoise ----------------------------------------------------------------------------


def test_white_noise_has_the_model_std():
    std, n = 0.3, 50_000  # 1e5 draws over both axes
    noise = MeasurementNoise(NoiseModel(white_std=std), np.random.default_rng(7))
    positions = np.column_stack([np.arange(n, dtype=float), np.full(n, 2.0)])
    z = noise.measure(np.arange(n), positions, DT)
    e = (z - positions).ravel()
    assert abs(e.mean()) < 3 * std / np.sqrt(e.size)
    assert abs(e.std() - std) < 3 * std / np.sqrt(2 * e.size)


@pytest.mark.parametrize("p", [0.0, 0.05, 0.3])
def test_dropout_fraction_matches_its_probability(p):
    n = 100_000
    noise = MeasurementNoise(NoiseModel(white_std=0.1, dropout=p), np.random.default_rng(8))
    z = noise.measure(np.arange(n), np.zeros((n, 2)), DT)
    dropped = np.isnan(z).all(axis=1)
    assert (np.isnan(z).any(axis=1) == dropped).all()  # whole rows only
    assert abs(dropped.mean() - p) <= 3 * np.sqrt(p * (1 - p) / n)
    assert np.isfinite(z[~dropped]).all()


def test_brownian_walk_has_increments_of_std_brownian_std_sqrt_dt():
    b, k, dt = 0.4, 20_000, 0.05
    noise = MeasurementNoise(NoiseModel(white_std=0.0, brownian_std=b), np.random.default_rng(9))
    ids, pos = np.array([42]), np.array([[10.0, -1.0]])
    walk = np.stack([noise.measure(ids, pos, dt)[0] - pos[0] for _ in range(k)])
    inc = np.diff(np.vstack([np.zeros(2), walk]), axis=0).ravel()
    std = b * np.sqrt(dt)
    assert abs(inc.std() - std) < 3 * std / np.sqrt(2 * inc.size)
    assert abs(inc.mean()) < 3 * std / np.sqrt(inc.size)
    # a walk, not white noise: it wanders far more than one increment (white: about 4.5 std)
    assert np.abs(walk).max() > 20 * std


def test_brownian_offset_persists_per_vehicle_and_a_new_id_starts_from_zero():
    b, n, k = 1.0, 20_000, 8
    std = b * np.sqrt(DT)
    noise = MeasurementNoise(NoiseModel(white_std=0.0, brownian_std=b),
                             np.random.default_rng(10))
    old = np.arange(n)
    for _ in range(k):
        before = noise.measure(old, np.zeros((n, 2)), DT)
    # the old ids leave for one step and come back alongside new ids
    noise.measure(np.array([10 * n]), np.zeros((1, 2)), DT)
    new = np.arange(n, 2 * n)
    both = np.concatenate([new, old])
    after = noise.measure(both, np.zeros((2 * n, 2)), DT)
    fresh, kept = after[:n].ravel(), after[n:]
    # a new id is one step from zero
    assert abs(fresh.std() - std) < 3 * std / np.sqrt(2 * fresh.size)
    # an old id continues its walk: one more increment on top of its offset
    step = (kept - before).ravel()
    assert abs(step.std() - std) < 3 * std / np.sqrt(2 * step.size)
    total = np.sqrt(k + 1) * std
    assert abs(kept.std() - total) < 3 * total / np.sqrt(2 * kept.size)


def test_same_seed_same_noise():
    model = NoiseModel(white_std=0.2, brownian_std=0.3, dropout=0.2)
    a = MeasurementNoise(model, np.random.default_rng(11))
    b = MeasurementNoise(model, np.random.default_rng(11))
    c = MeasurementNoise(model, np.random.default_rng(12))
    rng = np.random.default_rng(0)
    differ = False
    for k in range(5):
        ids = np.sort(rng.choice(20, size=10, replace=False))
        pos = rng.normal(size=(10, 2)) + k
        za, zb, zc = (noise.measure(ids, pos, DT) for noise in (a, b, c))
        np.testing.assert_array_equal(za, zb)
        differ |= not np.array_equal(za, zc, equal_nan=True)
    assert differ


@pytest.mark.parametrize("kwargs", [{"white_std": -0.1}, {"brownian_std": -1e-9},
                                    {"dropout": -0.1}, {"dropout": 1.0}, {"dropout": 1.5},
                                    {"white_std": float("nan")}])
def test_noise_model_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        NoiseModel(**kwargs)


def test_noise_model_accepts_zero_noise_and_returns_the_truth():
    noise = MeasurementNoise(NoiseModel(white_std=0.0), np.random.default_rng(0))
    pos = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(noise.measure(np.array([1, 2]), pos, DT), pos)


# -- traffic metrics -----------------------------------------------------------------------------


def test_model_of_direction():
    np.testing.assert_array_equal(model_of_direction(np.array([1, -1, -1, 1])), [1, 2, 2, 1])
    assert model_of_direction(1) == LEFT
    assert model_of_direction(-1) == RIGHT


def weights_with(alarms: dict[int, list[float]], t: int) -> np.ndarray:
    w = np.tile([0.9, 0.05, 0.05], (t, 1))
    for k, row in alarms.items():
        w[k] = row
    return w


def test_false_alarms_count_rising_edges_inside_the_straight_mask():
    left, right = [0.02, 0.96, 0.02], [0.02, 0.02, 0.96]
    alarms = {2: left, 3: left, 4: right,  # one alarm, rising at 2 (left then right)
              7: right, 8: right,  # rising at 7, outside the mask
              10: left,  # rising at 10
              12: [0.5, 0.45, 0.05],  # above 0.4 but not the largest: no alarm
              14: left, 15: left}  # rising at 14, outside; still on at 15 inside
    w = weights_with(alarms, 18)
    straight = np.ones(18, dtype=bool)
    straight[6:10] = False
    straight[14] = False
    assert false_alarms(w, straight, 0.9) == 2
    assert false_alarms(w, np.ones(18, dtype=bool), 0.9) == 4
    assert false_alarms(w, np.zeros(18, dtype=bool), 0.9) == 0
    assert false_alarms(w, straight, 0.4) == 2  # the step-12 row is no alarm at any threshold
    assert false_alarms(w, np.ones(18, dtype=bool), 0.97) == 0


def test_confusion_counts_truth_against_argmax():
    truth = np.array([0, 0, 0, 1, 1, 2, 2, 2])
    argmax = np.array([0, 1, 0, 1, 2, 2, 0, 2])
    w = np.full((8, 3), 0.1)
    w[np.arange(8), argmax] = 0.8
    want = np.array([[2, 1, 0], [0, 1, 1], [1, 0, 2]])
    np.testing.assert_array_equal(confusion(truth, w), want)
    assert confusion(truth, w).sum() == 8


def test_event_detections_matches_detection_time_on_the_event_window():
    first, dt, onset, end, threshold = 100, 0.1, 105, 125, 0.9
    t = 30
    w = np.full((t, 3), 1.0 / 3.0)
    k = np.arange(first, first + t)
    w[k >= 110] = [0.025, 0.95, 0.025]
    w[k == 115] = [0.6, 0.3, 0.1]  # a lapse: the lasting detection comes after it
    latency, detected = event_detections(w, onset, end, first, dt, threshold)
    assert detected == LEFT
    assert latency[LEFT] == pytest.approx((116 - onset) * dt, abs=1e-12)
    times = k * dt
    for j in range(3):
        want = detection_time(times, w, j, onset * dt, end * dt, threshold)
        np.testing.assert_allclose(latency[j], want, rtol=0, atol=1e-12, equal_nan=True)
    assert np.isnan(latency[[STRAIGHT, RIGHT]]).all()


def test_event_detections_reports_minus_one_when_nothing_is_detected():
    first, dt, onset, end = 0, 0.1, 5, 20
    w = np.tile([0.5, 0.3, 0.2], (30, 1))
    w[22:] = [0.0, 0.99, 0.01]  # detected only after the event's end
    latency, detected = event_detections(w, onset, end, first, dt, 0.9)
    assert detected == -1
    assert latency.shape == (3,)
    assert np.isnan(latency).all()


def test_an_imm_tracked_bank_with_pi_identity_is_the_classic_one_and_mixing_changes_it():
    """IMM with Pi = I is classic MMAE (the mixing is then the identity); Pi != I is not."""
    rng = np.random.default_rng(3)
    banks = {stay: TrackedBank(three_models(), DT, Q, R, P0, SPEED,
                               transition=transition_matrix(3, stay)) for stay in (1.0, 0.9)}
    classic = tracked()
    for k in range(30):
        ids = np.array([1, 2, 3]) if k < 20 else np.array([2, 3, 4])
        z = np.column_stack([ids * 40.0 + SPEED * DT * k, 0.05 * k * (ids - 2)])
        z = z + 0.05 * rng.standard_normal(z.shape)
        for tb in (classic, *banks.values()):
            tb.update(ids, z)
    np.testing.assert_array_equal(banks[1.0].ids, classic.ids)
    np.testing.assert_allclose(banks[1.0].bank.weights, classic.bank.weights, rtol=1e-10,
                               atol=1e-12)
    np.testing.assert_allclose(banks[1.0].bank.x, classic.bank.x, rtol=1e-10, atol=1e-10)
    assert np.abs(banks[0.9].bank.weights - classic.bank.weights).max() > 1e-3
    with pytest.raises(ValueError, match=r"an IMM bank takes no weight floor; got 0\.001"):
        TrackedBank(three_models(), DT, Q, R, P0, SPEED, weight_floor=1e-3,
                    transition=transition_matrix(3, 0.9))


@pytest.mark.parametrize("variant", ["imm", "lane_target_imm"])
def test_the_imm_variants_build_imm_banks_without_a_floor(variant):
    config = ManeuverBankConfig(imm_sojourn=2.0)
    tb = config.build(variant, DT, LaneMap.straight([0.0], 4.0), LaneChangeShape(), 0.05)
    assert isinstance(tb.bank, IMMBank)
    assert tb.bank.weight_floor == 0.0
    np.testing.assert_allclose(np.diag(tb.bank.transition), 1 - DT / 2.0, rtol=1e-15)
    with pytest.raises(ValueError, match=r"imm_sojourn must be > 0; got 0\.0"):
        ManeuverBankConfig(imm_sojourn=0.0)
