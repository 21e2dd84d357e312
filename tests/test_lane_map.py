"""Curvilinear projection and lane maps against hand-computed points and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from behavior_id.core.roads.lane_map import Lane, LaneMap
from behavior_id.core.roads.reference_path import ReferencePath

# -- straight: the road frame is the world frame, exactly --------------------------------------


def test_a_straight_reference_along_x_is_the_identity_bit_for_bit():
    path = ReferencePath(np.array([[0.0, 0.0], [1e4, 0.0]]))
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(-50, 1.1e4, 1000), rng.uniform(-20, 20, 1000)])
    s, d = path.project(xy)
    np.testing.assert_array_equal(s, xy[:, 0])
    np.testing.assert_array_equal(d, xy[:, 1])


# -- a kinked road: hand-computed points --------------------------------------------------------


def kinked() -> ReferencePath:
    """East for 10 m, then north-east (a 45 degree turn to the left) for 10 m."""
    return ReferencePath(np.array([[0.0, 0.0], [10.0, 0.0],
                                   [10.0 + 10 / np.sqrt(2), 10 / np.sqrt(2)]]))


@pytest.mark.parametrize(("point", "s", "d"), [
    ((5.0, 0.0), 5.0, 0.0),             # on the first segment
    # on the parallel 2 m to the left: between (0, 2) and the miter point (10 - 2 tan 22.5, 2)
    ((5.0, 2.0), 5.0 / (10.0 - 2 * np.tan(np.pi / 8)) * 10.0, 2.0),
    ((12.0, 2.0), 10.0 + 4 / np.sqrt(2), 0.0),   # on the second segment: (2, 2) along it
    ((10.0, 0.0), 10.0, 0.0),           # the vertex
    # the miter line at the vertex: d along N = (n0 + n1) / (1 + n0.n1), |N| = 1 / cos(22.5)
    ((10.0 - 2 * np.tan(np.pi / 8), 2.0), 10.0, 2.0),
    ((10.0 + 2 * np.tan(np.pi / 8), -2.0), 10.0, -2.0),   # outside the bend, on the miter too
])
def test_kinked_road_points_by_hand(point, s, d):
    got_s, got_d = kinked().project(np.array([point]))
    np.testing.assert_allclose([got_s[0], got_d[0]], [s, d], atol=1e-12)


def test_a_line_parallel_to_a_kinked_reference_has_constant_offset_and_linear_s():
    path = kinked()
    offset = 1.5
    # the miter-joined parallel: points P_i + offset N_i, linear in between
    corners = path.points + offset * path.miter
    lam = np.linspace(0.0, 1.0, 11)[:, None]
    line = np.concatenate([(1 - lam) * corners[i] + lam * corners[i + 1] for i in range(2)])
    s, d = path.project(line)
    np.testing.assert_allclose(d, offset, atol=1e-12)
    want_s = np.concatenate([10 * lam[:, 0], 10 + 10 * lam[:, 0]])
    np.testing.assert_allclose(s, want_s, atol=1e-12)


def test_beyond_the_ends_the_first_and_last_segments_extend():
    s, d = kinked().project(np.array([[-3.0, 1.0], [10 + 20 / np.sqrt(2), 20 / np.sqrt(2)]]))
    np.testing.assert_allclose(s, [-3.0, 30.0], atol=1e-12)
    np.testing.assert_allclose(d, [1.0, 0.0], atol=1e-12)


# -- a curved road: a circular arc, sampled densely, against the closed form ------------------


RADIUS = 200.0


def arc(k: int = 2001) -> ReferencePath:
    """A left-turning arc of radius 200 m from (0, 0) heading east, over 90 degrees."""
    phi = np.linspace(0.0, np.pi / 2, k)
    return ReferencePath(np.column_stack([RADIUS * np.sin(phi), RADIUS * (1 - np.cos(phi))]))


@pytest.mark.parametrize(("phi", "d"), [(0.3, 0.0), (0.7, 3.5), (1.2, -6.0), (0.05, 10.0)])
def test_arc_coordinates_match_the_closed_form(phi, d):
    # a point at angle phi, distance d to the left of the arc: radius R - d from the centre
    centre = np.array([0.0, RADIUS])
    point = centre + (RADIUS - d) * np.array([np.sin(phi), -np.cos(phi)])
    s, got_d = arc().project(point[None])
    # chords of a sampled arc lie within R (1 - cos(h / 2R)) of it: the closed form to that
    sag = RADIUS * (1 - np.cos(np.pi / 2 / 2000 / 2))
    np.testing.assert_allclose(s[0], RADIUS * phi, atol=1e-4 * RADIUS * phi + 1e-6)
    np.testing.assert_allclose(got_d[0], d, atol=2 * sag + 1e-9)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(-100, 450), st.floats(-8, 8))
def test_point_then_project_is_the_identity(s, d):
    path = arc(101)
    q = path.point(np.array([s]), np.array([d]))
    got_s, got_d = path.project(q)
    np.testing.assert_allclose([got_s[0], got_d[0]], [s, d], atol=1e-8)


def test_nan_rows_project_to_nan_and_bad_points_are_rejected():
    s, d = kinked().project(np.array([[np.nan, np.nan], [1.0, 0.0]]))
    assert np.isnan(s[0]) and np.isnan(d[0]) and s[1] == 1.0
    with pytest.raises(ValueError, match="at least two distinct vertices"):
        ReferencePath(np.array([[1.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(ValueError, match="turn by 120 degrees or more at vertex 1"):
        ReferencePath(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.1]]))
    with pytest.raises(ValueError, match="points must be finite"):
        ReferencePath(np.array([[0.0, 0.0], [np.inf, 0.0]]))


# -- lanes, slots and neighbours ----------------------------------------------------------------


def three_lanes() -> LaneMap:
    """Lanes 0, 1, 2 centred at y = 0, 3.5, 7 (growing to the left), 3.5 m wide."""
    return LaneMap.straight([0.0, 3.5, 7.0], 3.5)


def test_nearest_slot_and_virtual_slots_beyond_the_edges():
    lanes = three_lanes()
    row, shift = lanes.nearest_slot(np.zeros(6), np.array([0.4, 2.0, 6.0, 10.4, -3.6, -8.0]))
    np.testing.assert_array_equal(row, [0, 1, 2, 2, 0, 0])
    np.testing.assert_array_equal(shift, [0, 0, 0, 1, -1, -2])
    geometry = lanes.slot_geometry(np.zeros(6), row, shift)
    np.testing.assert_array_equal(geometry.centre, [0.0, 3.5, 7.0, 10.5, -3.5, -7.0])


def test_neighbours_are_the_next_lanes_or_virtual_slots():
    lanes = three_lanes()
    s = np.zeros(4)
    row, shift = np.array([0, 1, 2, 0]), np.array([0, 0, 0, -1])
    left = lanes.neighbour_slot(s, row, shift, +1)
    right = lanes.neighbour_slot(s, row, shift, -1)
    np.testing.assert_array_equal(lanes.slot_geometry(s, *left).centre, [3.5, 7.0, 10.5, 0.0])
    np.testing.assert_array_equal(lanes.slot_geometry(s, *right).centre, [-3.5, 0.0, 3.5, -7.0])


def ramp_map() -> LaneMap:
    """A main lane at y = 0 and an on-ramp whose centre rises as y = -8 + 0.02 (s - 100)^2 / 2
    over s = 100 .. 120 and runs at -4 after it until s = 200, where it ends."""
    s = np.linspace(0.0, 200.0, 401)
    centre = np.where(s < 100, -8.0, np.where(s < 120, -8.0 + 0.01 * (s - 100) ** 2,
                                              -4.0 + 0.0 * s))
    centre = np.where((s >= 100) & (s < 120), -8.0 + 0.01 * (s - 100) ** 2, centre)
    ramp = Lane(7, s, centre, np.full(len(s), 3.5), end=200.0)
    main = Lane(3, np.zeros(1), np.zeros(1), np.full(1, 3.5))
    return LaneMap(ReferencePath(np.array([[0.0, 0.0], [1000.0, 0.0]])), [main, ramp])


def test_a_bending_lane_has_the_slope_and_bend_of_its_centre_line():
    lanes = ramp_map()
    geometry = lanes.slot_geometry(np.array([50.0, 110.0, 150.0]), np.array([1, 1, 1]),
                                   np.zeros(3, np.int64))
    np.testing.assert_allclose(geometry.centre, [-8.0, -7.0, -4.0], atol=1e-9)
    np.testing.assert_allclose(geometry.slope, [0.0, 0.2, 0.0], atol=1e-9)
    np.testing.assert_allclose(geometry.bend, [0.0, 0.02, 0.0], atol=1e-9)


def test_a_lane_beyond_its_end_is_not_the_nearest_while_another_exists():
    lanes = ramp_map()
    row, _ = lanes.nearest_slot(np.array([150.0, 250.0]), np.array([-3.0, -3.0]))
    np.testing.assert_array_equal(lanes.lane_ids[row], [7, 3])
    np.testing.assert_array_equal(lanes.travel_centres(250.0), [0.0])
    np.testing.assert_array_equal(lanes.travel_centres(150.0), [0.0, -4.0])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"s": np.array([0.0, 0.0]), "centre": np.zeros(2), "width": np.ones(2)},
     "s must be non-empty and increasing"),
    ({"s": np.zeros(1), "centre": np.zeros(1), "width": np.zeros(1)}, "width must be > 0"),
    ({"s": np.zeros(1), "centre": np.zeros(1), "width": np.ones(1), "direction": 0},
     "direction must be \\+1 or -1"),
    ({"s": np.zeros(1), "centre": np.full(1, np.nan), "width": np.ones(1)},
     "centre must be finite"),
])
def test_bad_lanes_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Lane(0, **kwargs)
    with pytest.raises(ValueError, match="lane ids repeat"):
        LaneMap.straight([0.0, 1.0], 1.0, lane_ids=[4, 4])
