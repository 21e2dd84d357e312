"""Oracle tests of the onset-free lane-target models, the origin-lane rule, filter restarts and
the gain fit."""

from __future__ import annotations

import helpers
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from behavior_id.core.filters import kalman
from behavior_id.core.filters.mixture import combine
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models import motion_model
from behavior_id.core.models.lane_target import LaneTarget, fit_gains
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.bank_recipes import lane_target_models
from behavior_id.core.tracking.lane_reference import LaneReference
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.truth.synthetic_truth import simulate

SEEDS = range(6)
H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
WIDTH = 4.0


def random_model(rng, target):
    return LaneTarget(target, float(rng.uniform(2.5, 4.5)), float(rng.uniform(0.1, 5.0)),
                      float(rng.uniform(0.0, 4.0)), float(rng.uniform(-12.0, 4.0)))


def affine_form(model: LaneTarget, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``x_{k+1} = F x_k + g``, built by hand from the model's equations."""
    k_y, k_v = model.stiffness, model.damping
    F = np.array([[1.0, dt, 0.0, 0.0],
                  [0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, 1.0, dt],
                  [0.0, 0.0, -dt * k_y, 1.0 - dt * k_v]])
    g = np.array([0.0, 0.0, 0.0, dt * k_y * (model.centre + model.offset)])
    return F, g


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("target", ["straight", "left", "right"])
def test_transition_and_jacobian_equal_the_hand_built_affine_map(seed, target):
    rng = np.random.default_rng(seed)
    model, dt = random_model(rng, target), float(rng.choice([0.04, 0.1, 0.25]))
    F, g = affine_form(model, dt)
    states = rng.uniform(-20, 30, (25, 4))
    np.testing.assert_allclose(model.transition(states, dt), states @ F.T + g, rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(model.jacobian(states, dt), np.broadcast_to(F, (25, 4, 4)),
                               rtol=0, atol=1e-14)


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_matches_central_difference(seed):
    rng = np.random.default_rng(seed)
    model, dt = random_model(rng, ["straight", "left", "right"][seed % 3]), 0.1
    x = rng.uniform(-10, 30, 4)
    jac = np.empty((4, 4))
    for j in range(4):
        h = np.zeros(4)
        h[j] = 1e-6 * max(1.0, abs(x[j]))
        jac[:, j] = (model.transition(x + h, dt) - model.transition(x - h, dt)) / (2 * h[j])
    np.testing.assert_allclose(model.jacobian(x, dt), jac, rtol=0, atol=1e-7)


def bent_params(rng, target: str) -> tuple[np.ndarray, float, float]:
    """Packed parameters of a lane-target model whose target lane bends: slope g, bend b."""
    params = random_model(rng, target).params.copy()
    g, b = float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.01, 0.01))
    params[7], params[8] = g, b
    return params, g, b


@pytest.mark.parametrize("seed", SEEDS)
def test_a_bending_target_lane_adds_its_slope_and_bend_closed_form(seed):
    """vy' = vy + T (k_y (y_t - y) - k_v (vy - g vx) + b vx^2), and x, vx, y as before."""
    rng = np.random.default_rng(seed)
    params, g, b = bent_params(rng, ["straight", "left", "right"][seed % 3])
    _, amplitude, _, centre, k_y, k_v = params[:6]
    dt = float(rng.choice([0.04, 0.1]))
    states = rng.uniform(-20, 30, (25, 4))
    x, vx, y, vy = states.T
    want = np.column_stack([x + vx * dt, vx, y + vy * dt,
                            vy + dt * (k_y * (centre + amplitude - y) - k_v * (vy - g * vx)
                                       + b * vx ** 2)])
    np.testing.assert_allclose(motion_model.transition(states, params, dt), want, rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_a_bending_target_lanes_jacobian_matches_central_difference(seed):
    rng = np.random.default_rng(seed)
    params, _, _ = bent_params(rng, ["straight", "left", "right"][seed % 3])
    for x in rng.uniform(-10, 30, (5, 4)):
        jac = np.empty((4, 4))
        for j in range(4):
            h = np.zeros(4)
            h[j] = 1e-6 * max(1.0, abs(x[j]))
            jac[:, j] = (motion_model.transition(x + h, params, 0.1)
                         - motion_model.transition(x - h, params, 0.1)) / (2 * h[j])
        np.testing.assert_allclose(motion_model.jacobian(x, params, 0.1), jac, rtol=0,
                                   atol=1e-7)


def test_a_vehicle_holding_a_bending_lanes_centre_is_what_the_model_predicts():
    """On y_t(x) = a x^2 / 2 the model's straight step keeps a vehicle on the centre line (to
    the Euler step's O(T^2)), where the model without slope and bend falls behind."""
    a, vx, dt = 2e-3, 20.0, 0.1
    model = LaneTarget("straight", WIDTH, 0.3, 1.0)
    x = np.array([0.0, vx, 0.0, 0.0])
    with_bend, without = x.copy(), x.copy()
    for _ in range(50):
        params = model.params.copy()
        params[3], params[7], params[8] = a * with_bend[0] ** 2 / 2, a * with_bend[0], a
        with_bend = motion_model.transition(with_bend, params, dt)
        plain = model.params.copy()
        plain[3] = a * without[0] ** 2 / 2
        without = motion_model.transition(without, plain, dt)
    centre = a * with_bend[0] ** 2 / 2
    assert abs(with_bend[2] - centre) < 0.05 * centre  # the Euler step's lag, a few per cent
    assert abs(without[2] - a * without[0] ** 2 / 2) > 0.3 * centre  # it lags far behind


def test_targets_are_left_positive_in_the_road_frame():
    """ISO 8855: a left lane change steers towards +y, a right one towards -y."""
    x = np.array([0.0, 25.0, 0.0, 0.0])
    vy = {t: LaneTarget(t, WIDTH, 1.0, 1.0).transition(x, 0.1)[3]
          for t in ("straight", "left", "right")}
    assert vy["straight"] == 0.0
    assert vy["left"] == pytest.approx(0.4) and vy["right"] == pytest.approx(-0.4)


@pytest.mark.parametrize("target", ["left", "right"])
def test_simulated_lane_change_settles_one_lane_over_without_reversing(target):
    """highway-env's gains (damping ratio 0.87) overshoot by well under 1 % of a lane."""
    model = LaneTarget(target, 3.5, 1 / 3, 1.0, centre=-3.5)
    path = simulate(model.params, np.array([0.0, 25.0, -3.5, 0.0]), 300, 0.1)
    progress = (path[:, 2] + 3.5) / model.offset  # 0 in the origin lane, 1 in the target
    assert abs(progress[-1] - 1.0) < 1e-3
    assert progress.max() < 1.01 and progress.min() >= 0.0
    assert np.all(np.diff(progress)[: np.argmax(progress)] >= 0)  # no reversal before arrival


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("sloping", [False, True])
def test_ekf_step_equals_filterpy_linear_kalman_filter_with_input(seed, sloping):
    """The model is affine, so the EKF is filterpy's KF with ``B u = g``; a target lane with a
    slope g (and no bend) keeps it affine, with ``T k_v g`` in F's vx column."""
    rng = np.random.default_rng(seed)
    model, dt = random_model(rng, ["straight", "left", "right"][seed % 3]), 0.1
    F, g = affine_form(model, dt)
    params = model.params.copy()
    if sloping:
        params[7] = float(rng.uniform(-0.2, 0.2))
        F[3, 1] = dt * model.damping * params[7]
    Q, R, P0 = (helpers.random_spd(rng, 4, 1e-2), helpers.random_spd(rng, 2, 0.05),
                helpers.random_spd(rng, 4, 1.0))
    kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=1)
    kf.F, kf.B, kf.H, kf.Q, kf.R = F, g[:, None], H, Q, R
    kf.x = rng.normal(0, 1, 4) + np.array([0, 25, model.centre, 0])
    kf.P = P0.copy()
    x, P = kf.x.copy(), P0.copy()
    for _ in range(40):
        z = rng.normal(0, 1, 2) + np.array([x[0], x[2]])
        x, P = kalman.predict(x, P, params, Q, dt)
        kf.predict(u=np.array([1.0]))
        np.testing.assert_allclose(x, kf.x, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(P, kf.P, rtol=1e-10, atol=1e-10)
        x, P, log_lik, _ = kalman.update(x, P, z, R)
        kf.update(z)
        np.testing.assert_allclose(x, kf.x, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(P, kf.P, rtol=1e-10, atol=1e-10)
        assert log_lik == pytest.approx(kf.log_likelihood, rel=1e-10, abs=1e-10)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"target": "up"}, "target must be one of"),
    ({"lane_width": -1.0}, "lane_width must be >= 0; got -1.0"),
    ({"stiffness": 0.0}, "stiffness must be > 0; got 0.0"),
    ({"damping": -0.5}, "damping must be >= 0; got -0.5"),
    ({"centre": float("nan")}, "centre"),
])
def test_bad_arguments_name_the_value(kwargs, message):
    args = {"target": "left", "lane_width": 3.5, "stiffness": 1.0, "damping": 1.0} | kwargs
    with pytest.raises(ValueError, match=message):
        LaneTarget(**args)


# -- the gain fit ---------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_fit_recovers_the_gains_of_noiseless_model_trajectories(seed):
    rng = np.random.default_rng(seed)
    k_y, k_v, dt = rng.uniform(0.2, 6.0), rng.uniform(0.5, 5.0), 0.1
    offsets, ys = [], []
    for _ in range(4):
        target = rng.choice(["left", "right"])
        model = LaneTarget(str(target), WIDTH, k_y, k_v)
        path = simulate(model.params, np.array([0.0, 25.0, 0.0, rng.normal(0, 0.1)]), 60, dt)
        ys.append(path[:, 2])
        offsets.append(path[:, 2] - model.offset)
    fit = fit_gains(offsets, ys, dt)
    np.testing.assert_allclose(fit[:2], [k_y, k_v], rtol=1e-8)
    assert fit[2] < 1e-8


def test_fit_rejects_too_few_samples_and_mismatched_shapes():
    with pytest.raises(ValueError, match="at least 3 acceleration samples"):
        fit_gains([np.zeros(3)], [np.zeros(3)], 0.1)
    with pytest.raises(ValueError, match="equal shapes"):
        fit_gains([np.zeros(5)], [np.zeros(6)], 0.1)


# -- filter restarts ------------------------------------------------------------------------------


def three_track_bank(rng) -> MMAEBank:
    """Three tracks whose three filters have drifted apart over a few random measurements."""
    models = lane_target_models(WIDTH, 1.0, 1.5)
    x0 = rng.normal(0, 1, (3, 4)) + np.array([0, 25, 0, 0])
    bank = MMAEBank(models, 0.1, 1e-3 * np.eye(4), 0.01 * np.eye(2), x0,
                    helpers.random_spd(rng, 4, 1.0), n_tracks=3)
    for k in range(5):
        bank.step(rng.normal(0, 0.5, (3, 2)) + np.array([2.5 * k, 0]))
    bank.set_log_weights(np.log(rng.dirichlet(np.ones(3), 3)))
    return bank


def test_restart_sets_chosen_filters_to_the_combined_estimate_only():
    rng = np.random.default_rng(3)
    bank = three_track_bank(rng)
    before_x, before_P = bank.model_x.copy(), bank.model_P.copy()
    want_x, want_P = combine(bank.weights, before_x, before_P)
    mask = np.array([[True, False, True], [False, False, False], [False, True, False]])
    bank.restart_models(mask)
    for i, j in np.ndindex(3, 3):
        if mask[i, j]:
            np.testing.assert_allclose(bank.model_x[i, j], want_x[i], atol=1e-14)
            np.testing.assert_allclose(bank.model_P[i, j], want_P[i], atol=1e-14)
        else:
            np.testing.assert_array_equal(bank.model_x[i, j], before_x[i, j])
            np.testing.assert_array_equal(bank.model_P[i, j], before_P[i, j])
    # the combined estimate is recomputed from the restarted filters (eqs 4-5)
    x, P = combine(bank.weights, bank.model_x, bank.model_P)
    np.testing.assert_allclose(bank.x, x, atol=1e-13)
    np.testing.assert_allclose(bank.P, P, atol=1e-13)


@pytest.mark.parametrize("mask", [np.ones((3, 2), bool), np.ones((3, 3), int)])
def test_restart_rejects_a_wrong_mask(mask):
    bank = three_track_bank(np.random.default_rng(0))
    with pytest.raises(ValueError, match="mask must be boolean of shape \\(3, 3\\)"):
        bank.restart_models(mask)


# -- the origin-lane rule -------------------------------------------------------------------------


def uniform() -> LaneMap:
    """One lane at y = 0 and virtual lanes every WIDTH beside it: lane centres at k WIDTH."""
    return LaneMap.straight([0.0], WIDTH)


def slots_at(centres) -> np.ndarray:
    """Slots of the uniform map whose centres are ``centres``."""
    return np.column_stack([np.zeros(len(centres), np.int64),
                            np.round(np.asarray(centres) / WIDTH).astype(np.int64)])


def rule_inputs(y, vy, centre, weights, vy_var=0.0):
    n = len(y)
    x = np.column_stack([np.zeros(n), np.full(n, 25.0), y, vy])
    P = np.broadcast_to(np.diag([1.0, 1.0, 0.01, vy_var]), (n, 4, 4)).copy()
    return slots_at(centre), x, P, np.log(np.asarray(weights, float))


def centres_of(rule: LaneReference, slots: np.ndarray) -> np.ndarray:
    return rule.lane_map.slot_geometry(np.zeros(len(slots)), slots[:, 0], slots[:, 1]).centre


def test_birth_slots_are_the_nearest_lane_centres():
    rule = LaneReference(uniform())
    x0 = np.array([[0, 25, -1.9, 0], [0, 25, -2.1, 0], [0, 25, 6.5, 0.0]])
    np.testing.assert_array_equal(centres_of(rule, rule.birth(x0)), [0.0, -4.0, 8.0])


def test_origin_moves_only_once_settled_past_the_boundary():
    rule = LaneReference(uniform(), settle_fraction=0.05)
    # left lane change from 0 towards 4: past the boundary but still moving towards it,
    # within 0.2 m of the new centre, and not yet past the boundary
    y, vy = np.array([2.5, 3.85, 1.9]), np.array([0.8, 0.1, 0.8])
    weights = np.tile([0.01, 0.98, 0.01], (3, 1))
    slots, log_w, moved, _ = rule.update(*rule_inputs(y, vy, [0, 0, 0], weights))
    np.testing.assert_array_equal(moved, [False, True, False])
    np.testing.assert_array_equal(centres_of(rule, slots), [0.0, 4.0, 0.0])
    w = np.exp(log_w)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(w[1], [1 - 2e-3, 1e-3, 1e-3], atol=1e-12)  # handed to straight
    np.testing.assert_allclose(w[[0, 2]], weights[[0, 2]], rtol=1e-12)


@pytest.mark.parametrize(("vy", "vy_var", "moved"), [
    (-0.3, 0.01, True),    # turning back, 3 std beyond zero
    (-0.3, 0.04, False),   # turning back, but within 2 std of zero
    (0.05, 0.0, False),    # still approaching
])
def test_a_vehicle_turning_back_before_settling_has_changed_lanes(vy, vy_var, moved):
    rule = LaneReference(uniform(), settle_fraction=0.05, noise_margin=2.0)
    inputs = rule_inputs(np.array([3.6]), np.array([vy]), [0.0], [[0.01, 0.98, 0.01]], vy_var)
    assert rule.update(*inputs)[2][0] == moved


def reversed_weights(keep, on, other, restart=1e-3):
    """After a left lane change's reversal: (keep the new lane, left on, right back home)."""
    w = np.array([on, 0.0, keep + other]) + restart
    return w / w.sum()


@pytest.mark.parametrize(("vy", "weights"), [
    (-0.5, [0.1, 0.8, 0.1]),   # turned back beyond the noise
    (0.3, [0.6, 0.3, 0.1]),    # still moving on, but the return to the old lane is likelier
])
def test_a_reversal_after_the_crossing_is_the_lane_change_back(vy, weights):
    rule = LaneReference(uniform(), reversal=True)
    inputs = rule_inputs(np.array([2.5]), np.array([vy]), [0.0], [weights], vy_var=0.01)
    slots, log_w, moved, nearest = rule.update(*inputs)
    assert moved[0]
    np.testing.assert_array_equal(centres_of(rule, slots), [4.0])  # the new lane is the origin
    np.testing.assert_array_equal(centres_of(rule, nearest), [4.0])
    # the old lane's keeping becomes the change back (right), the move on the new lane's keeping
    np.testing.assert_allclose(np.exp(log_w[0]), reversed_weights(*weights), rtol=1e-12)
    # without the reversal rule the first is a settled lane change and the second goes on
    plain = LaneReference(uniform()).update(*inputs)
    assert plain[2][0] == (vy < 0)
    if vy < 0:
        np.testing.assert_allclose(np.exp(plain[1][0]), [1 - 2e-3, 1e-3, 1e-3], atol=1e-12)


def test_a_turn_back_inside_the_crossing_back_step_is_a_reversal_too():
    rule = LaneReference(uniform(), reversal=True)
    weights = [[0.1, 0.8, 0.1]]
    was_past = slots_at([4.0])  # the last step's estimate was past the boundary, in lane 4
    # back in the old lane and moving home (3 std): the lane change back, as above
    back = rule_inputs(np.array([1.7]), np.array([-0.3]), [0.0], weights, vy_var=0.01)
    slots, log_w, moved, _ = rule.update(*back, previous=was_past)
    assert moved[0]
    np.testing.assert_array_equal(centres_of(rule, slots), [4.0])
    np.testing.assert_allclose(np.exp(log_w[0]), reversed_weights(0.1, 0.8, 0.1), rtol=1e-12)
    # not told where the track was, the rule cannot see it: straight driving in lane 0
    assert not rule.update(*back)[2][0]
    # back, but not yet moving home beyond the noise: no move, and the track still counts as
    # back from lane 4 at the next step, until it is within a quarter lane of its centre
    slow = rule_inputs(np.array([1.7]), np.array([-0.1]), [0.0], weights, vy_var=0.01)
    slots, _, moved, nearest = rule.update(*slow, previous=was_past)
    assert not moved[0]
    np.testing.assert_array_equal(centres_of(rule, slots), [0.0])
    np.testing.assert_array_equal(centres_of(rule, nearest), [4.0])
    later = rule_inputs(np.array([1.5]), np.array([-0.4]), [0.0], weights, vy_var=0.01)
    assert rule.update(*later, previous=nearest)[2][0]
    home = rule_inputs(np.array([0.9]), np.array([-0.1]), [0.0], weights, vy_var=0.01)
    np.testing.assert_array_equal(centres_of(rule, rule.update(*home, previous=nearest)[3]),
                                  [0.0])
    # a track that was in its own lane at the last step is not reversed by moving to its centre
    assert not rule.update(*back, previous=slots_at([0.0]))[2][0]


def test_apply_restarts_every_filter_of_a_moved_track_from_the_combined_estimate():
    rng = np.random.default_rng(1)
    models = lane_target_models(WIDTH, 1.0, 1.5)
    x0 = np.array([[0, 25, 3.9, 0.0], [0, 25, 0.1, 0.0]])
    bank = MMAEBank(models, 0.1, 1e-3 * np.eye(4), 0.01 * np.eye(2), x0,
                    helpers.random_spd(rng, 4, 0.01), n_tracks=2)
    bank.step(np.array([[2.5, 3.92], [2.5, 0.08]]))  # the filters drift apart
    bank.set_log_weights(np.log([[0.01, 0.98, 0.01], [0.98, 0.01, 0.01]]))
    assert np.ptp(bank.model_x[0], axis=0).max() > 0
    combined, kept = bank.x.copy(), bank.model_x[1].copy()
    rule = LaneReference(uniform())
    slots, _, _ = rule.apply(bank, slots_at([0.0, 0.0]))
    np.testing.assert_array_equal(centres_of(rule, slots), [4.0, 0.0])
    np.testing.assert_array_equal(bank.starts, [[4.0] * 3, [0.0] * 3])
    np.testing.assert_allclose(bank.model_x[0], np.broadcast_to(combined[0], (3, 4)), atol=1e-14)
    assert bank.weights[0].argmax() == 0
    np.testing.assert_array_equal(bank.model_x[1], kept)


def test_the_models_take_the_lane_geometry_of_their_slots_at_the_track_station():
    """Three lanes at 0, 3.5, 7 and an on-ramp at -3.5 that bends up until s = 120 and ends
    at s = 200: the left and right models target the neighbours' centres, slopes and bends."""
    s = np.linspace(0.0, 200.0, 401)
    ramp_centre = np.where(s < 100, -7.0, np.where(s < 120, -7.0 + 0.01 * (s - 100) ** 2,
                                                   -3.0))
    from behavior_id.core.roads.lane_map import Lane
    from behavior_id.core.roads.reference_path import ReferencePath

    lanes = LaneMap(ReferencePath(np.array([[0.0, 0.0], [1e3, 0.0]])),
                    [*LaneMap.straight([0.0, 3.5, 7.0], 3.5).lanes,
                     Lane(9, s, ramp_centre, np.full(len(s), 3.5), end=200.0)])
    rule = LaneReference(lanes)
    x = np.array([[110.0, 20.0, -6.0, 0.0], [110.0, 20.0, 0.2, 0.0], [300.0, 20.0, 7.1, 0.0]])
    slots = rule.birth(x)
    np.testing.assert_array_equal(lanes.lane_ids[slots[:, 0]], [9, 0, 2])
    geometry = rule.geometry(x, slots, (0, 1, -1))
    # track 0 in the ramp at s = 110: centre -6, slope 0.2, bend 0.02; left neighbour lane 0
    np.testing.assert_allclose(geometry[0, 0], [-6.0, 0.0, 0.2, 0.02], atol=1e-9)
    np.testing.assert_allclose(geometry[0, 1], [-6.0, 6.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(geometry[0, 2], [-6.0, -3.5, 0.2, 0.02], atol=1e-9)  # virtual
    # track 1 in lane 0: its right neighbour is the ramp, which bends there
    np.testing.assert_allclose(geometry[1, 2], [0.0, -6.0, 0.2, 0.02], atol=1e-9)
    # track 2 beyond the ramp's end, in the leftmost lane: a virtual lane to its left
    np.testing.assert_allclose(geometry[2, 1], [7.0, 3.5, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(geometry[2, 2], [7.0, -3.5, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"settle_fraction": 0.5}, "settle_fraction must be in \\(0, 0.5\\); got 0.5"),
    ({"restart_weight": 0.0}, "restart_weight must be in \\(0, 1\\); got 0.0"),
    ({"dormant_weight": 1.0}, "dormant_weight must be in \\[0, 1\\); got 1.0"),
    ({"noise_margin": -1.0}, "noise_margin must be >= 0; got -1.0"),
])
def test_rule_rejects_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LaneReference(uniform(), **kwargs)


# -- the bank variant -----------------------------------------------------------------------------


def test_lane_target_variant_is_built_from_the_calibrated_shape_and_anchored_at_lanes():
    config = ManeuverBankConfig(damping=0.9)
    tracked = config.build("lane_target", 0.1, uniform(), LaneChangeShape(80.0, 0.3, 1.2), 0.05)
    tracked.update(np.array([7, 9]), np.array([[10.0, -4.3], [30.0, 1.7]]))
    params = tracked.bank.model_params
    np.testing.assert_array_equal(params[:, :, 4], 0.3)  # calibrated stiffness
    np.testing.assert_array_equal(params[:, :, 5], 0.9)  # the config's own damping wins
    np.testing.assert_array_equal(params[0, :, 1], [0.0, WIDTH, -WIDTH])
    np.testing.assert_array_equal(tracked.bank.starts, [[-4.0] * 3, [0.0] * 3])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"length": 0.0}, "length must be > 0; got 0.0"),
    ({"stiffness": -1.0}, "stiffness must be > 0; got -1.0"),
    ({"damping": -1.0}, "damping must be >= 0; got -1.0"),
])
def test_lane_change_shape_rejects_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LaneChangeShape(**kwargs)
    with pytest.raises(ValueError, match=message):
        ManeuverBankConfig(**kwargs)


def test_dormant_filters_restart_every_step_when_asked():
    rng = np.random.default_rng(2)
    bank = three_track_bank(rng)
    bank.set_log_weights(np.log([[0.95, 0.04, 0.01], [0.5, 0.3, 0.2], [0.02, 0.97, 0.01]]))
    before, combined = bank.model_x.copy(), bank.x.copy()
    LaneReference(uniform(), dormant_weight=0.05).apply(bank, np.zeros((3, 2), np.int64))
    dormant = np.array([[False, True, True], [False] * 3, [True, False, True]])
    for i, j in np.ndindex(3, 3):
        want = combined[i] if dormant[i, j] else before[i, j]
        np.testing.assert_allclose(bank.model_x[i, j], want, atol=1e-14)


# -- longitudinal acceleration (the ego's brake and accelerate candidates) ----------------------


@pytest.mark.parametrize("acceleration", [-6.0, 2.0])
def test_acceleration_closed_form_and_stop_at_zero_speed(acceleration):
    model = LaneTarget("straight", WIDTH, 1.0, 1.0, acceleration=acceleration)
    path = simulate(model.params, np.array([0.0, 20.0, 0.0, 0.0]), 60, 0.1)
    k = np.arange(61)
    speed = np.maximum(20.0 + acceleration * 0.1 * k, 0.0)
    np.testing.assert_allclose(path[:, 1], speed, atol=1e-12)
    # x_{k+1} = x_k + vx_k T: the position is the left Riemann sum of the speed
    np.testing.assert_allclose(path[1:, 0], np.cumsum(speed[:-1]) * 0.1, atol=1e-10)
    assert np.all(np.diff(path[:, 0]) >= 0)  # braking never reverses


@pytest.mark.parametrize("seed", SEEDS)
def test_ekf_predict_with_acceleration_equals_filterpy(seed):
    rng = np.random.default_rng(seed)
    model = LaneTarget("left", WIDTH, 0.3, 1.0, acceleration=-6.0)
    dt = 0.1
    F, g = affine_form(model, dt)
    g[1] = model.acceleration * dt
    Q, P0 = helpers.random_spd(rng, 4, 1e-2), helpers.random_spd(rng, 4, 1.0)
    kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=1)
    kf.F, kf.B, kf.Q = F, g[:, None], Q
    kf.x, kf.P = np.array([0.0, 12.0 + rng.uniform(), 0.0, 0.0]), P0.copy()
    x, P = kf.x.copy(), P0.copy()
    for _ in range(19):  # the speed stays positive: 12 m/s at 6 m/s^2 lasts 2 s
        x, P = kalman.predict(x, P, model.params, Q, dt)
        kf.predict(u=np.array([1.0]))
        np.testing.assert_allclose(x, kf.x, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(P, kf.P, rtol=1e-10, atol=1e-10)
    for _ in range(20):  # stopped: vx' = 0 and d vx' / d vx = 0
        x, P = kalman.predict(x, P, model.params, Q, dt)
    F_stop = F.copy()
    F_stop[1, 1] = 0.0
    np.testing.assert_allclose(model.jacobian(x, dt), F_stop, atol=1e-14)
    assert x[1] == 0.0
