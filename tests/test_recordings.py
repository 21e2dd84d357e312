"""Readers of recorded trajectories on real and format-exact files, the estimated lane map
against hand-computed points, and every bad input giving a one-line error naming the file."""

from __future__ import annotations

import gzip
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from behavior_id.adapters.recordings import FORMATS, detect_format, read
from behavior_id.adapters.recordings import commonroad_scenario as commonroad
from behavior_id.adapters.recordings.ngsim_trajectories import COLUMNS as NGSIM_COLUMNS
from behavior_id.adapters.recordings.ngsim_trajectories import FOOT, ZONE_COLUMNS
from behavior_id.core.roads.lane_estimation import estimate_lanes, moving_average
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.recording import Recording, check

DATA = Path(__file__).resolve().parent / "data"
I80 = DATA / "ngsim_i80"
ROAD_CSV = I80 / "i80_dev_road_frame.csv.gz"
LANES_CSV = I80 / "i80_dev_lanes.csv"
NGSIM_FILE = I80 / "i80_dev_ngsim_layout.csv.gz"
US101 = DATA / "commonroad" / "USA_US101-26_1_T-1.xml"
HIGHD = DATA / "highd"


@pytest.fixture(scope="module")
def i80() -> pd.DataFrame:
    return pd.read_csv(ROAD_CSV)


@pytest.fixture(scope="module")
def us101() -> Recording:
    (recording,) = read(US101)
    return recording


def road_and_lane(recording: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Road-frame positions, nearest lane row and the offset from its centre per row."""
    road = recording.lanes.to_road(recording.xy)
    row, shift = recording.lanes.nearest_slot(road[:, 0], road[:, 1])
    centre = recording.lanes.slot_geometry(road[:, 0], row, shift).centre
    return road, row, road[:, 1] - centre


def lane_keeping(recording: Recording, row: np.ndarray) -> list[np.ndarray]:
    """Row indices of each track that stays in one lane (20 samples or more)."""
    tracks = []
    for k in range(recording.n_tracks):
        mine = np.flatnonzero(recording.track == k)
        if len(mine) >= 20 and np.all(row[mine] == row[mine[0]]):
            tracks.append(mine)
    return tracks


# -- format detection ---------------------------------------------------------------------------


@pytest.mark.parametrize(("path", "fmt"), [(ROAD_CSV, "csv"), (NGSIM_FILE, "ngsim"),
                                           (US101, "commonroad"), (HIGHD, "highd"),
                                           (HIGHD / "01_tracks.csv", "highd")])
def test_the_format_is_detected_from_the_path(path, fmt):
    assert detect_format(path) == fmt
    assert fmt in FORMATS


# -- the road-frame CSV: real NGSIM I-80 lane keeping ------------------------------------------


def test_road_frame_csv_keeps_the_sources_values_ids_and_lanes(i80):
    (recording,) = read(ROAD_CSV, lanes=LANES_CSV)
    assert recording.n_rows == len(i80) == 34805
    assert recording.n_tracks == 75
    assert recording.dt == pytest.approx(0.1)
    assert sorted(recording.track_ids.tolist()) == sorted(i80["track_id"].unique().tolist())
    # the file is grouped by track already: rows keep their order
    np.testing.assert_array_equal(recording.xy, i80[["x", "y"]].to_numpy())
    np.testing.assert_array_equal(recording.lane, i80["lane"].to_numpy())
    np.testing.assert_array_equal(recording.track_ids[recording.track], i80["track_id"])
    # the road frame is the world frame; lane ids grow to the left
    lanes = recording.lanes
    np.testing.assert_array_equal(lanes.to_road(recording.xy[:100]), recording.xy[:100])
    centres = [lanes.lanes[lanes.row_of(i)].centre[0] for i in (0, 1, 2)]
    assert centres == sorted(centres) == [-8.765, -5.15, -1.43]


def test_lane_keeping_vehicles_sit_within_a_lane_of_their_lanes_centre(i80):
    (recording,) = read(ROAD_CSV, lanes=LANES_CSV)
    rows = [recording.lanes.row_of(i) for i in recording.lane]
    centre = np.array([lane.centre[0] for lane in recording.lanes.lanes])[rows]
    offset = recording.xy[:, 1] - centre
    assert np.max(np.abs(offset)) < 3.66
    assert np.mean(np.abs(offset) < 0.5 * 3.66) > 0.99


def test_the_lane_map_estimated_from_the_lane_column_follows_the_lanes_along_the_road(i80):
    (fixed,) = read(ROAD_CSV, lanes=LANES_CSV)
    (estimated,) = read(ROAD_CSV)
    lanes = estimated.lanes
    assert sorted(lanes.lane_ids.tolist()) == [0, 1, 2]
    x, y, lane = i80["x"].to_numpy(), i80["y"].to_numpy(), i80["lane"].to_numpy()
    centre = np.empty(len(x))
    for i in (0, 1, 2):
        mine = lane == i
        centre[mine] = lanes.lanes[lanes.row_of(i)].at(x[mine])[0]
        # close to the lane's single median, but varying along the road
        c = lanes.lanes[lanes.row_of(i)].centre
        median = fixed.lanes.lanes[fixed.lanes.row_of(i)].centre[0]
        assert np.max(np.abs(c - median)) < 0.8
        assert np.std(c) > 0.1
        width = lanes.lanes[lanes.row_of(i)].width
        assert 3.3 < np.median(width) < 4.2
    median = np.array([fixed.lanes.lanes[fixed.lanes.row_of(i)].centre[0] for i in lane])
    per_track = pd.DataFrame({"track": i80["track_id"], "about_estimate": y - centre,
                              "about_median": y - median}).groupby("track").std()
    # the centre along the road explains part of the vehicles' lateral spread
    assert per_track["about_estimate"].mean() < 0.9 * per_track["about_median"].mean()


def test_reading_and_checking_a_large_road_frame_csv_is_vectorised(tmp_path):
    n_tracks, per_track = 400, 500  # 200 000 rows
    t = np.tile(np.arange(per_track) * 0.1, n_tracks) + np.repeat(np.arange(n_tracks) * 0.5,
                                                                    per_track)
    frame = pd.DataFrame({
        "track_id": np.repeat(np.arange(n_tracks), per_track), "t": np.round(t, 1),
        "x": np.tile(np.arange(per_track) * 2.5, n_tracks),
        "y": np.repeat((np.arange(n_tracks) % 3) * 3.5, per_track), "lane": 0})
    frame["lane"] = (frame["y"] / 3.5).astype(int)
    path = tmp_path / "large.csv"
    frame.to_csv(path, index=False)
    lanes = tmp_path / "lanes.csv"
    lanes.write_text("lane,centre,width\n0,0,3.5\n1,3.5,3.5\n2,7,3.5\n")
    read(path, lanes=lanes)
    start = time.perf_counter()
    (recording,) = read(path, lanes=lanes)
    elapsed = time.perf_counter() - start
    assert recording.n_rows == 200_000
    # about 0.1 s on one core; a loop per row in Python would take seconds
    assert elapsed < 1.0


# -- the estimated lane map against hand-computed points ---------------------------------------


def test_moving_average_keeps_a_line_and_the_ends_by_hand():
    np.testing.assert_allclose(moving_average(np.array([1.0, 3.0, 5.0, 7.0]), 3),
                               [1.0, 3.0, 5.0, 7.0])
    # (1 + 2 + 4) / 3 inside; the ends reflect: (2*1 - 2 + 1 + 2) / 3 = 1
    np.testing.assert_allclose(moving_average(np.array([1.0, 2.0, 4.0]), 3), [1.0, 7 / 3, 4.0])
    np.testing.assert_allclose(moving_average(np.array([1.0, 2.0, 4.0]), 1), [1.0, 2.0, 4.0])


def test_estimated_lanes_by_hand():
    # lane 0: bin [0, 10) holds d = 0, 1, 5 (median 1); bin [10, 20) d = 2, 2, 2; bin [20, 30)
    # d = 4, 4, 4. Lane 1: d = 3.5 in the first two bins only.
    s = np.array([1, 2, 3, 11, 12, 13, 21, 22, 23, 4, 5, 6, 14, 15, 16], dtype=float)
    d = np.array([0, 1, 5, 2, 2, 2, 4, 4, 4, 3.5, 3.5, 3.5, 3.5, 3.5, 3.5])
    lane = np.array([0] * 9 + [1] * 6)
    zero, one = estimate_lanes(s, d, lane, bin_length=10.0, min_bin_rows=3,
                               smoothing_bins=1)
    np.testing.assert_allclose(zero.at(np.array([5.0, 15.0, 25.0]))[0], [1.0, 2.0, 4.0])
    np.testing.assert_allclose(one.at(np.array([5.0, 15.0]))[0], [3.5, 3.5])
    # widths from the neighbouring centres: at s = 5 the gap is 2.5, at 15 it is 1.5 (clipped
    # to 2.5); at 25 lane 0 has no neighbour
    np.testing.assert_allclose(zero.at(np.array([5.0, 15.0, 25.0]))[1], [2.5, 2.5, 3.66])
    assert (zero.start, zero.end, one.start, one.end) == (-np.inf, np.inf, -np.inf, np.inf)
    # smoothed over three bins: (1 + 2 + 4) / 3 in the middle, the ends kept
    zero, _ = estimate_lanes(s, d, lane, bin_length=10.0, min_bin_rows=3, widths=3.5)
    np.testing.assert_allclose(zero.at(np.array([5.0, 15.0, 25.0]))[0], [1.0, 7 / 3, 4.0])
    np.testing.assert_allclose(zero.width, 3.5)


def test_a_lane_with_data_only_further_along_begins_inside_the_map():
    s = np.concatenate([np.linspace(0, 199, 400), np.linspace(100, 199, 200)])
    d = np.concatenate([np.zeros(400), np.full(200, -3.6)])
    lane = np.array([0] * 400 + [1] * 200)
    main, ramp = estimate_lanes(s, d, lane)
    assert (main.start, main.end) == (-np.inf, np.inf)
    assert (ramp.start, ramp.end) == (100.0, np.inf)
    np.testing.assert_allclose(ramp.at(np.array([150.0]))[0], -3.6)
    np.testing.assert_allclose(main.at(np.array([150.0]))[1], 3.6)


# -- NGSIM raw files: I-80 rows back-converted to the published layout in feet -----------------


def test_ngsim_layout_reads_in_metres_with_the_vehicles_ids(i80):
    (recording,) = read(NGSIM_FILE)
    assert recording.dt == pytest.approx(0.1)
    # vehicle 398 has two pieces 8.7 s apart: two tracks; 1350's two pieces, one frame apart,
    # are one track with a missing sample
    assert sorted(recording.track_ids.tolist()) == sorted(
        ["80", "116", "144", "224", "232", "398#1", "398#2", "1350"])
    vehicle = np.array([int(str(k).split("#")[0]) for k in recording.track_ids])[recording.track]
    source = i80[(i80["track_id"] // 100).isin([80, 116, 144, 224, 232, 398, 1350])]
    assert recording.n_rows == len(source) == 3504
    # feet to metres, Local_Y along, -Local_X to the left: the road-frame file's values
    merged = pd.DataFrame({"v": vehicle, "t": np.round(recording.t, 1), "x": recording.xy[:, 0],
                           "y": recording.xy[:, 1], "Lane_ID": recording.lane})
    source = source.assign(v=source["track_id"] // 100)
    source = source.assign(t=np.round(source["t"] - source["t"].min(), 1))
    both = merged.merge(source, on=["v", "t"], suffixes=("", "_source"))
    assert len(both) == 3504
    np.testing.assert_allclose(both["x"], both["x_source"], atol=1e-3)
    np.testing.assert_allclose(both["y"], both["y_source"], atol=1e-3)
    np.testing.assert_array_equal(both["Lane_ID"], 3 - both["lane"])
    steps = np.diff(recording.t)[np.diff(recording.track) == 0]
    assert np.isclose(steps, 0.2).sum() == 1  # 1350's missing frame
    # Lane_ID 1 is the leftmost lane: the largest centre
    lanes = recording.lanes
    centre = {i: float(np.median(lanes.lanes[lanes.row_of(i)].centre)) for i in (1, 2, 3)}
    assert centre[1] > centre[2] > centre[3]
    _, row, offset = road_and_lane(recording)
    for mine in lane_keeping(recording, row):
        assert np.max(np.abs(offset[mine])) < 0.5 * lanes.lanes[row[mine[0]]].width.max()


def ngsim_frame() -> pd.DataFrame:
    return pd.read_csv(NGSIM_FILE)


def test_ngsim_headerless_text_and_the_release_with_zones_and_locations(tmp_path):
    frame = ngsim_frame()
    (reference,) = read(NGSIM_FILE)
    text = tmp_path / "trajectories-0400-0415.txt"
    text.write_text(frame.to_csv(sep=" ", header=False, index=False))
    assert detect_format(text) == "ngsim"
    (plain,) = read(text)
    np.testing.assert_array_equal(plain.xy, reference.xy)
    # the 24-column release with a Location column: two sites become two recordings
    zoned = frame.copy()
    for column in ZONE_COLUMNS:
        zoned[column] = 0
    zoned = zoned[list(NGSIM_COLUMNS[:14] + ZONE_COLUMNS + NGSIM_COLUMNS[14:])]
    other = zoned.copy()
    other["Vehicle_ID"] += 5000
    both = pd.concat([zoned.assign(Location="i-80"), other.assign(Location="us-101")])
    both.columns = [c.lower() if c.startswith("v_") else c for c in both.columns]
    path = tmp_path / "ngsim_all_sites.csv"
    both.to_csv(path, index=False)
    first, second = read(path)
    assert first.name == "ngsim_all_sites.csv (i-80)"
    assert second.name == "ngsim_all_sites.csv (us-101)"
    assert first.n_rows == second.n_rows == reference.n_rows
    np.testing.assert_array_equal(second.xy, first.xy)


def test_ngsim_directions_are_roads_of_their_own_with_s_along_travel(tmp_path):
    frame = ngsim_frame()
    towards = frame.assign(Direction=2)
    away = frame.assign(Direction=4, Vehicle_ID=frame["Vehicle_ID"] + 5000,
                        Local_Y=3000.0 - frame["Local_Y"], Local_X=80.0 - frame["Local_X"])
    zoned = pd.concat([towards, away])
    for column in ZONE_COLUMNS[:4] + ZONE_COLUMNS[5:]:
        zoned[column] = 0
    path = tmp_path / "arterial.csv"
    zoned.to_csv(path, index=False)
    first, second = read(path)
    assert (first.name, second.name) == ("arterial.csv (direction 2)",
                                         "arterial.csv (direction 4)")
    for recording in (first, second):
        road = recording.lanes.to_road(recording.xy)
        same = np.diff(recording.track) == 0
        assert np.all(np.diff(road[:, 0])[same] > 0)
    # the other direction's road frame is (s, d) = (-x, -y): the mirrored rows land where the
    # originals are, shifted by the mirror's offsets
    np.testing.assert_allclose(second.lanes.to_road(second.xy),
                               first.xy + np.array([-3000 * FOOT, 80 * FOOT]), atol=1e-9)


def test_the_i80_conversion_script_reproduces_the_shipped_files(tmp_path, monkeypatch):
    import importlib.util

    spec = importlib.util.spec_from_file_location("convert_i80_dev", I80 / "convert_i80_dev.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    if not script.SOURCE.is_file():
        pytest.skip(f"{script.SOURCE} is not here")
    monkeypatch.setattr(script, "HERE", tmp_path)
    script.main(script.SOURCE)
    for name in ("i80_dev_road_frame.csv.gz", "i80_dev_lanes.csv",
                 "i80_dev_ngsim_layout.csv.gz"):
        assert (tmp_path / name).read_bytes() == (I80 / name).read_bytes(), name


# -- CommonRoad: real NGSIM US-101 on a lanelet map --------------------------------------------


def test_commonroad_tracks_are_the_obstacles_states(us101):
    from commonroad.common.file_reader import CommonRoadFileReader

    scenario, _ = CommonRoadFileReader(str(US101)).open()
    assert us101.dt == pytest.approx(0.1)
    assert us101.n_tracks == len(scenario.dynamic_obstacles) == 27
    assert us101.n_rows == 1591
    obstacle = scenario.dynamic_obstacles[3]
    mine = us101.track == us101.track_ids.tolist().index(obstacle.obstacle_id)
    states = [obstacle.initial_state, *obstacle.prediction.trajectory.state_list]
    np.testing.assert_array_equal(us101.xy[mine], [state.position for state in states])
    np.testing.assert_allclose(us101.t[mine], [0.1 * state.time_step for state in states])


def test_commonroad_lanes_are_the_lanelet_chains(us101):
    lanes = us101.lanes
    # 12 lanelets in 2 pieces: 6 chains, named after their first lanelet
    assert sorted(lanes.lane_ids.tolist()) == [17, 30, 49, 51, 53, 55]
    order = [lane.lane_id for lane in sorted(lanes.lanes, key=lambda lane: -lane.centre.mean())]
    assert order == [30, 49, 51, 53, 55, 17]  # left to right across the road
    # the reference is the middle mainline lane's smoothed centre line
    assert abs(lanes.lanes[lanes.row_of(51)].centre).max() < 0.05
    # the on-ramp / auxiliary lane (17) bends in from the right
    ramp = lanes.lanes[lanes.row_of(17)].centre
    assert ramp[0] < ramp[-1] - 1.0
    width = np.concatenate([lane.width for lane in lanes.lanes])
    assert width.min() > 3.0
    assert width.max() < 4.2
    road, row, offset = road_and_lane(us101)
    assert np.all(np.diff(road[:, 0])[np.diff(us101.track) == 0] > 0)  # all drive along +s
    keeping = lane_keeping(us101, row)
    assert len(keeping) >= 15
    assert np.median([np.std(offset[mine]) for mine in keeping]) < 0.25
    for mine in keeping:
        assert np.max(np.abs(offset[mine])) < 0.5 * lanes.lanes[row[mine[0]]].width.max()


def centre_bends(recording: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Along every lane-keeping track: |second difference| of its lane's centre per step, and
    whether the step lies within 5 m of a lanelet joint; and the lane-relative offsets."""
    from commonroad.common.file_reader import CommonRoadFileReader

    scenario, _ = CommonRoadFileReader(str(US101)).open()
    joints = np.array([lanelet.center_vertices[0]
                       for chain in commonroad.lanelet_chains(scenario.lanelet_network)
                       for lanelet in chain[1:]])
    assert len(joints) == 6
    joint_s = recording.lanes.to_road(joints)[:, 0]
    road, row, offset = road_and_lane(recording)
    centre = road[:, 1] - offset
    bend, near = [], []
    for mine in lane_keeping(recording, row):
        s = road[mine, 0]
        bend.append(np.abs(np.diff(centre[mine], 2)))
        near.append(np.min(np.abs(s[1:-1, None] - joint_s[None, :]), axis=1) < 5.0)
    return np.concatenate(bend), np.concatenate(near), offset


def test_commonroad_lane_centres_are_smooth_where_the_lanelets_join(us101, monkeypatch):
    bend, near, offset = centre_bends(us101)
    assert near.sum() > 25
    # the lane centre under a vehicle bends by under 5 mm per 0.1 s step at the joints and
    # elsewhere; the vehicles' own lane-relative positions change by far more
    assert bend[near].max() < 5e-3
    assert bend.max() < 5e-3
    assert np.mean(np.abs(np.diff(offset))) > 20 * np.mean(bend)
    # without the smoothing, the lanelets' kinks bend it by up to 44 mm per step
    monkeypatch.setattr(commonroad, "SMOOTHING_LENGTH", commonroad.SAMPLE_SPACING)
    (raw,) = read(US101)
    raw_bend, raw_near, _ = centre_bends(raw)
    assert raw_bend[raw_near].max() > 0.02


def synthetic_commonroad(path: Path, lanelets: list, obstacles: list) -> Path:
    """A CommonRoad 2020a file of straight lanelets and obstacles at 0.1 s."""

    def points(tag, pts):
        inner = "".join(f"<point><x>{x:.4f}</x><y>{y:.4f}</y></point>" for x, y in pts)
        return f"<{tag}>{inner}</{tag}>"

    def state(k, p, heading):
        return (f"<position><point><x>{p[0]:.4f}</x><y>{p[1]:.4f}</y></point></position>"
                f"<orientation><exact>{heading}</exact></orientation><time><exact>{k}</exact>"
                f"</time><velocity><exact>20.0</exact></velocity><acceleration><exact>0.0"
                f"</exact></acceleration>")

    parts = ['<?xml version="1.0" ?>\n<commonRoad author="t" affiliation="t" '
             'benchmarkID="ZAM_Test-1_1_T-1" commonRoadVersion="2020a" date="2026-01-01" '
             'source="test" timeStepSize="0.1">',
             "<location><geoNameId>-999</geoNameId><gpsLatitude>999</gpsLatitude>"
             "<gpsLongitude>999</gpsLongitude></location><scenarioTags><highway/></scenarioTags>"]
    for i, centre_y, x, sign in lanelets:
        x = x if sign > 0 else x[::-1]
        left = np.column_stack([x, np.full(len(x), centre_y + sign * 1.75)])
        right = np.column_stack([x, np.full(len(x), centre_y - sign * 1.75)])
        parts.append(f'<lanelet id="{i}">{points("leftBound", left)}'
                     f'{points("rightBound", right)}<laneletType>highway</laneletType></lanelet>')
    for i, xy, heading in obstacles:
        trajectory = "".join(f"<state>{state(k, p, heading)}</state>"
                             for k, p in enumerate(xy[1:], 1))
        parts.append(f'<dynamicObstacle id="{i}"><type>car</type><shape><rectangle><length>4.5'
                     f'</length><width>1.8</width></rectangle></shape><initialState>'
                     f'{state(0, xy[0], heading)}</initialState><trajectory>{trajectory}'
                     f'</trajectory></dynamicObstacle>')
    parts.append("</commonRoad>")
    path.write_text("\n".join(parts))
    return path


def test_commonroad_two_directions_and_a_lane_that_begins_inside_the_map(tmp_path):
    x = np.linspace(0.0, 200.0, 21)
    k = np.arange(30.0)
    path = synthetic_commonroad(
        tmp_path / "two_way.xml",
        [(1, 0.0, x, 1), (2, 3.5, x, 1), (3, -3.5, np.linspace(60, 200, 15), 1),
         (4, 7.5, x, -1), (5, 11.0, x, -1)],
        [(100, np.column_stack([10 + 2 * k, np.full(30, 0.1)]), 0.0),
         (101, np.column_stack([190 - 2 * k, np.full(30, 7.4)]), np.pi),
         (102, np.column_stack([70 + 1.5 * k, np.full(30, -3.4)]), 0.0)])
    along, against = read(path)
    assert along.track_ids.tolist() == [100, 102]
    assert against.track_ids.tolist() == [101]
    ramp = along.lanes.lanes[along.lanes.row_of(3)]
    assert ramp.start == pytest.approx(60.0) and ramp.end == np.inf
    assert along.lanes.lanes[along.lanes.row_of(1)].start == -np.inf
    # each direction's road frame has s along its travel and d to its left
    for recording, lane_id in ((along, 1), (against, 4)):
        road = recording.lanes.to_road(recording.xy)
        assert np.all(np.diff(road[:, 0])[np.diff(recording.track) == 0] > 0)
        centre = recording.lanes.lanes[recording.lanes.row_of(lane_id)].centre[0]
        assert abs(road[recording.track == 0, 1] - centre).max() < 0.2
    assert sorted(against.lanes.lane_ids.tolist()) == [4, 5]
    assert against.lanes.lanes[against.lanes.row_of(5)].centre[0] < against.lanes.lanes[
        against.lanes.row_of(4)].centre[0]  # lane 5 lies right of lane 4 for that traffic


# -- highD: the synthetic, format-exact recording ----------------------------------------------


def test_highd_gives_two_directions_in_one_iso_world_frame():
    upper, lower = read(HIGHD)
    assert upper.name == "01_tracks.csv (upper lanes, towards -x)"
    assert upper.dt == lower.dt == pytest.approx(0.04)
    assert upper.track_ids.tolist() == [1, 2, 3] and lower.track_ids.tolist() == [4, 5, 6]
    assert sorted(upper.lanes.lane_ids.tolist()) == [2, 3, 4]
    assert sorted(lower.lanes.lane_ids.tolist()) == [6, 7, 8]
    tracks = pd.read_csv(HIGHD / "01_tracks.csv")
    first = tracks.iloc[0]
    # ISO world: the box's centre, y flipped; t = frame / 25
    np.testing.assert_allclose(upper.xy[0], [first.x + first.width / 2,
                                             -(first.y + first.height / 2)])
    assert upper.t[0] == pytest.approx(first.frame / 25)
    for recording in (upper, lower):
        road = recording.lanes.to_road(recording.xy)
        same = np.diff(recording.track) == 0
        vx = np.diff(road[:, 0])[same] / np.diff(recording.t)[same]
        assert vx.min() > 20.0  # both directions drive at +vx in their own road frames
        # every row lies in the lane its laneId names
        lanes = recording.lanes
        rows = np.array([lanes.row_of(i) for i in recording.lane])
        centre = np.array([lane.centre[0] for lane in lanes.lanes])[rows]
        width = np.array([lane.width[0] for lane in lanes.lanes])[rows]
        assert np.all(np.abs(road[:, 1] - centre) <= 0.5 * width + 0.01)


@pytest.mark.parametrize(("vehicle", "side"), [(2, 1), (3, -1), (5, 1), (6, -1)])
def test_highd_lane_changes_go_to_the_named_side_of_travel(vehicle, side):
    recording = next(r for r in read(HIGHD) if vehicle in r.track_ids.tolist())
    mine = recording.track == recording.track_ids.tolist().index(vehicle)
    d = recording.lanes.to_road(recording.xy[mine])[:, 1]
    assert side * (d[-1] - d[0]) == pytest.approx(3.75, abs=0.02)


# -- every bad input: one line naming the file and the problem ---------------------------------


def csv_file(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


GOOD = "track_id,t,x,y\n1,0.0,0.0,0.0\n1,0.1,2.0,0.1\n1,0.2,4.0,0.1\n2,0.0,5.0,3.5\n2,0.1,7.0,3.5\n"
LANES = "lane,centre,width\n0,0.0,3.5\n1,3.5,3.5\n"


def bad_road_csv(body: str, lanes: str = LANES):
    def make(tmp_path):
        return (csv_file(tmp_path, "bad.csv", body),
                csv_file(tmp_path, "lanes.csv", lanes) if lanes is not None else None)
    return make


BAD_INPUTS = {
    "unknown format": (bad_road_csv("a,b\n1,2\n"), "bad.csv: unknown format"),
    "missing column": (bad_road_csv("track_id,t,x\n1,0,0\n"), "bad.csv: unknown format"),
    "missing column, format given": (
        bad_road_csv("track_id,t,x,lane\n1,0,0,0\n"), "bad.csv: missing column(s) y"),
    "malformed": (bad_road_csv(GOOD + "1,0.3,6.0,0.1,9,9\n"), "bad.csv: malformed table"),
    "not a number": (bad_road_csv(GOOD.replace("2.0,0.1", "two,0.1")),
                     "bad.csv: column x is not a number in line 3: 'two'"),
    "nan position": (bad_road_csv(GOOD.replace("2.0,0.1", "2.0,")), "position is not finite"),
    "inf position": (bad_road_csv(GOOD.replace("2.0,0.1", "inf,0.1")), "position is not finite"),
    "time goes back": (bad_road_csv(GOOD.replace("1,0.2,4.0", "1,0.05,4.0")),
                       "bad.csv: rows are not in time order within their track (track 1 goes "
                       "back in time"),
    "duplicated (track, t)": (bad_road_csv(GOOD.replace("1,0.2,4.0", "1,0.1,4.0")),
                              "bad.csv: track 1 repeats time at t = 0.1 s"),
    "off the grid": (bad_road_csv(GOOD.replace("2,0.1,7.0", "2,0.15,7.0")),
                     "bad.csv: t = 0.15 s (track 2) is not on the sampling grid"),
    "lane map does not cover": (bad_road_csv(GOOD.replace("5.0,3.5", "5.0,30.0")),
                                "bad.csv: the lane map does not cover track 2"),
    "no lanes at all": (bad_road_csv(GOOD, None), "bad.csv: no lane map: give a lanes file "
                                                  "(--lanes"),
    "lane not in the map": (bad_road_csv("track_id,t,x,y,lane\n1,0,0,0,0\n1,0.1,1,0,4\n"),
                            "bad.csv: lane 4 in line 3 is not in the lane map"),
    "lane not an integer": (bad_road_csv("track_id,t,x,y,lane\n1,0,0,0,0\n1,0.1,1,0,0.5\n"),
                            "bad.csv: column lane must hold whole numbers; line 3"),
    "header only": (bad_road_csv("track_id,t,x,y\n"), "bad.csv: no trajectory rows"),
    "one sample per track": (bad_road_csv("track_id,t,x,y\n1,0,0,0\n2,0,5,0\n"),
                             "bad.csv: no track has two samples"),
    "lanes: bad width": (bad_road_csv(GOOD, "lane,centre,width\n0,0,0\n"),
                         "lanes.csv: lane 0 has width 0.0 (line 2); it must be finite and > 0"),
    "lanes: a lane twice": (bad_road_csv(GOOD, "lane,centre,width\n0,0,3\n0,3,3\n"),
                            "lanes.csv: lane 0 is listed twice"),
    "lanes: missing column": (bad_road_csv(GOOD, "lane,centre\n0,0\n"),
                              "lanes.csv: missing column(s) width"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_a_bad_road_frame_csv_gives_one_line_naming_the_file_and_the_problem(tmp_path, case):
    make, message = BAD_INPUTS[case]
    path, lanes = make(tmp_path)
    fmt = "csv" if case == "missing column, format given" else None
    with pytest.raises(ValueError) as caught:
        read(path, fmt, lanes)
    text = str(caught.value)
    assert "\n" not in text
    assert text.startswith(("bad.csv: ", "lanes.csv: "))
    assert message in text


def one_line_error(path, *args) -> str:
    with pytest.raises(ValueError) as caught:
        read(path, *args)
    text = str(caught.value)
    assert "\n" not in text
    assert text.startswith(Path(path).name + ":") or text.startswith(Path(path).name + " (")
    return text


def test_missing_files_empty_files_and_unknown_formats(tmp_path):
    assert "no such file" in one_line_error(tmp_path / "nothing.csv")
    assert "no such file" in one_line_error(tmp_path / "nothing.xml")
    assert "unknown format 'sumo'" in one_line_error(US101, "sumo")
    assert "a lanes file is for the csv format" in one_line_error(US101, None, LANES_CSV)
    empty = csv_file(tmp_path, "empty.csv", "")
    assert "unknown format" in one_line_error(empty)
    assert "empty (no header row)" in one_line_error(empty, "csv")
    broken = tmp_path / "broken.csv.gz"
    broken.write_bytes(b"\x1f\x8b not really gzip")
    assert "cannot read it" in one_line_error(broken)
    folder = tmp_path / "folder"
    folder.mkdir()
    assert "holds no highD NN_tracks.csv" in one_line_error(folder)


def test_bad_ngsim_files(tmp_path):
    frame = ngsim_frame()
    repeated = pd.concat([frame.iloc[:5], frame.iloc[4:5], frame.iloc[5:]])
    path = tmp_path / "repeated.csv"
    repeated.to_csv(path, index=False)
    assert "repeats time" in one_line_error(path)
    path = tmp_path / "no_lane.csv"
    frame.drop(columns=["Total_Frames"]).to_csv(path, index=False)
    assert "missing column(s) Total_Frames of an NGSIM" in one_line_error(path)
    path = tmp_path / "nan.csv"
    frame.assign(Local_X=frame["Local_X"].where(frame.index != 7)).to_csv(path, index=False)
    assert "position is not finite" in one_line_error(path)
    path = tmp_path / "backwards.csv"
    frame.iloc[[0, 2, 1, *range(3, len(frame))]].to_csv(path, index=False)
    assert "goes back in time" in one_line_error(path)
    path = tmp_path / "text.csv"
    frame.assign(Local_Y=frame["Local_Y"].astype(str).where(frame.index != 3, "x")).to_csv(
        path, index=False)
    assert "column Local_Y is not a number in line 5: 'x'" in one_line_error(path)


def highd_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "highd"
    folder.mkdir(parents=True)
    for path in HIGHD.glob("01_*.csv"):
        (folder / path.name).write_bytes(path.read_bytes())
    return folder


def test_bad_highd_files(tmp_path):
    folder = highd_copy(tmp_path)
    (folder / "01_tracksMeta.csv").unlink()
    assert "its companion 01_tracksMeta.csv is missing" in one_line_error(folder / "01_tracks.csv")
    folder = highd_copy(tmp_path / "b")
    meta = pd.read_csv(folder / "01_tracksMeta.csv")
    meta.loc[2, "drivingDirection"] = 3
    meta.to_csv(folder / "01_tracksMeta.csv", index=False)
    with pytest.raises(ValueError, match=r"^01_tracksMeta.csv: track 3 has drivingDirection 3"):
        read(folder)
    folder = highd_copy(tmp_path / "c")
    info = pd.read_csv(folder / "01_recordingMeta.csv")
    info["upperLaneMarkings"] = "7.8;x"
    info.to_csv(folder / "01_recordingMeta.csv", index=False)
    with pytest.raises(ValueError, match=r"^01_recordingMeta.csv: upperLaneMarkings must be"):
        read(folder)
    folder = highd_copy(tmp_path / "d")
    tracks = pd.read_csv(folder / "01_tracks.csv")
    tracks.loc[10, "frame"] = tracks.loc[9, "frame"]
    tracks.to_csv(folder / "01_tracks.csv", index=False)
    assert "repeats time" in one_line_error(folder / "01_tracks.csv")
    folder = highd_copy(tmp_path / "e")
    tracks = pd.read_csv(folder / "01_tracks.csv").drop(columns=["laneId"])
    tracks.to_csv(folder / "01_tracks.csv", index=False)
    assert "missing column(s) laneId" in one_line_error(folder / "01_tracks.csv")


def test_bad_commonroad_files(tmp_path):
    broken = tmp_path / "broken.xml"
    broken.write_text("<commonRoad><lanelet id='1'>")
    assert "not a CommonRoad scenario commonroad-io can read" in one_line_error(broken)
    x = np.linspace(0.0, 100.0, 11)
    k = np.arange(10.0)
    off_road = synthetic_commonroad(
        tmp_path / "off_road.xml", [(1, 0.0, x, 1)],
        [(7, np.column_stack([10 + 2 * k, np.full(10, 20.0)]), 0.0)])
    assert "the lane map does not cover track 7" in one_line_error(off_road)
    no_obstacle = synthetic_commonroad(tmp_path / "empty.xml", [(1, 0.0, x, 1)], [])
    assert "no dynamic obstacle" in one_line_error(no_obstacle)


def test_every_returned_recording_has_passed_the_checks(i80):
    for path, lanes in ((ROAD_CSV, LANES_CSV), (ROAD_CSV, None), (NGSIM_FILE, None),
                        (US101, None), (HIGHD, None)):
        for recording in read(path, lanes=lanes):
            assert check(recording) is recording
            assert isinstance(recording.lanes, LaneMap)


def test_the_gzip_samples_are_plain_gzip():
    with gzip.open(ROAD_CSV, "rt") as stream:
        assert stream.readline().strip() == "track_id,t,x,y,lane"
    assert FOOT == 0.3048
