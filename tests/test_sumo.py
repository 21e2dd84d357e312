"""SUMO as a traffic source: the network, its lane map, the recording and its lane truth."""

import dataclasses
from pathlib import Path

import libsumo
import numpy as np
import pandas as pd
import pytest
import traci.constants as tc

from behavior_id.adapters.sumo.intent import LaneChangeIntent
from behavior_id.adapters.sumo.network import EDGE_LENGTH, build_network
from behavior_id.adapters.sumo.traffic import RECORD_FIELDS, record_episode, running
from behavior_id.benchmarks.sumo import run_sumo_benchmark
from behavior_id.config.loading import ConfigError, load_toml
from behavior_id.config.scenario import (
    LaneChangeSetting,
    NoiseLevel,
    Scenario,
    SumoRoad,
    load,
)
from behavior_id.core.roads.reference_path import ReferencePath
from behavior_id.core.truth.lane_change_events import lane_change_events

ROOT = Path(__file__).resolve().parents[1]
WIDTH = 3.5
SL2015 = LaneChangeSetting("sl2015", model="SL2015")
LC2013 = LaneChangeSetting("lc2013", model="LC2013", duration=5.0)
#: A 1.5 km road at the scenarios' traffic: about 40 vehicles, filled after 50 s.
ROAD = SumoRoad(points=((0.0, 0.0), (1500.0, 0.0)), lanes=4, lane_width=WIDTH, flow=3000.0,
                warmup=50.0, observe_from=100.0)


def scenario(setting, road=ROAD, duration=40.0):
    return Scenario("sumo_test", (setting,), (NoiseLevel("white_5cm"),), simulator="sumo",
                    sumo=road, duration=duration)


def arc(radius=1000.0, turn=0.6, pieces=12, lead=500.0):
    """A straight lead-in, then an arc turning left: lane 0's centre line."""
    angle = np.linspace(0.0, turn, pieces + 1)
    x = np.concatenate([[0.0], lead + radius * np.sin(angle)])
    y = np.concatenate([[0.0], radius * (1.0 - np.cos(angle))])
    return tuple(map(tuple, np.column_stack([x, y]).tolist()))


@pytest.fixture(scope="module")
def recorded():
    """One episode per model on the same road and seed."""
    out = {}
    for setting in (SL2015, LC2013):
        rows, ego, lanes = record_episode(scenario(setting), setting, 3)
        assert ego is None
        out[setting.model] = (rows, lanes)
    return out


def frame(rows):
    return pd.DataFrame(rows).sort_values(["vehicle", "step"], kind="stable")


def events(table):
    return pd.DataFrame(lane_change_events(
        *(table[c].to_numpy() for c in ("vehicle", "step", "lane", "target", "side",
                                        "target_offset")), WIDTH))


# -- network and lane map ----------------------------------------------------------------------

def test_straight_network_puts_lanes_at_multiples_of_the_width(tmp_path):
    road = SumoRoad(points=((0.0, 0.0), (1200.0, 0.0)), lanes=3, lane_width=WIDTH)
    net = build_network(road, tmp_path)
    assert net.edges == ("e0", "e1", "e2")  # at most EDGE_LENGTH each
    assert np.all(np.diff(net.stations) <= EDGE_LENGTH)
    lanes = net.lanes
    np.testing.assert_array_equal(lanes.lane_ids, [0, 1, 2])
    for lane in lanes.lanes:
        assert lane.constant and len(lane.s) == 1
        assert lane.centre[0] == lane.lane_id * WIDTH and lane.width[0] == WIDTH
    ref = lanes.reference.points
    np.testing.assert_array_equal(ref[[0, -1]], [[0.0, 0.0], [1200.0, 0.0]])
    points = np.array([[0.0, 0.0], [17.25, 1.5], [611.0, -2.0], [1199.5, 7.0]])
    np.testing.assert_array_equal(lanes.to_road(points), points)  # road frame = world frame


def test_bent_network_keeps_lanes_parallel_along_the_bend(tmp_path):
    points = arc()
    road = SumoRoad(points=points, lanes=4, lane_width=WIDTH, observe_to=1000.0)
    net = build_network(road, tmp_path)
    assert len(net.edges) == int(np.ceil(road.length / EDGE_LENGTH))
    # lane 0 of the network is the described centre line, and the road frame's reference
    _, d = ReferencePath(np.array(points)).project(np.asarray(net.lanes.reference.points))
    assert np.abs(d).max() < 1e-5
    assert net.lanes.reference.total_length == pytest.approx(road.length, abs=1e-4)
    for lane in net.lanes.lanes:
        assert lane.constant, f"lane {lane.lane_id} is not parallel to lane 0"
        assert lane.centre[0] == pytest.approx(lane.lane_id * WIDTH, abs=1e-5)
    # a point on lane 2's centre in the bend is 7 m left of the reference
    s = np.array([900.0])
    world = net.lanes.to_world(np.column_stack([s, [2 * WIDTH]]))
    assert net.lanes.nearest_slot(*net.lanes.to_road(world).T)[0][0] == 2


# -- the recording -----------------------------------------------------------------------------

def test_rows_have_the_recording_fields_and_types(recorded):
    from behavior_id.adapters.highway.traffic_recording import TRUTH_FIELDS

    rows, _ = recorded["SL2015"]
    assert tuple(rows) == RECORD_FIELDS
    assert set(rows) == {"step", "vehicle", "x", "y", "world_x", "world_y", "direction",
                         *TRUTH_FIELDS}
    assert len({len(v) for v in rows.values()}) == 1 and len(rows["step"]) > 1000
    for name in ("step", "vehicle", "direction", "lane", "target", "side"):
        assert rows[name].dtype == np.int64, name
    assert rows["crashed"].dtype == bool
    steps = scenario(SL2015).steps
    np.testing.assert_array_equal(np.unique(rows["step"]), np.arange(steps + 1))
    assert np.all(rows["direction"] == 1) and set(np.unique(rows["side"])) == {-1, 0, 1}
    # the observed stretch only
    first, last = ROAD.observed
    assert rows["x"].min() >= first and rows["x"].max() <= last


def test_road_frame_is_the_iso_world_frame_on_a_straight_road(recorded):
    rows, _ = recorded["SL2015"]
    np.testing.assert_array_equal(rows["x"], rows["world_x"])
    np.testing.assert_array_equal(rows["y"], rows["world_y"])
    # SUMO's lane k lies k widths to the LEFT (+y) of lane 0
    centred = (rows["side"] == 0) & (np.abs(rows["target_offset"]) < 0.01)
    np.testing.assert_allclose(rows["y"][centred], WIDTH * rows["lane"][centred], atol=0.011)
    assert set(np.unique(rows["lane"][centred])) == {0, 1, 2, 3}


def test_on_a_bent_road_sumo_offsets_agree_with_the_road_frame():
    road = SumoRoad(points=arc(), observe_to=1000.0, warmup=40.0)
    rows, _, _ = record_episode(scenario(LC2013, road, 20.0), LC2013, 1)
    assert np.ptp(rows["world_y"]) > 100.0  # the traffic follows the bend
    # SUMO's lateral offset from the target lane (the truth) is the road frame's
    np.testing.assert_allclose(rows["target_offset"], rows["y"] - WIDTH * rows["target"],
                               atol=1e-5)
    assert np.any(rows["side"] != 0)


def test_vehicle_ids_are_stable_and_given_in_order_of_first_sight(recorded):
    table = frame(recorded["SL2015"][0])
    ids = np.unique(table["vehicle"])
    np.testing.assert_array_equal(ids, np.arange(len(ids)))
    first_seen = table.groupby("vehicle")["step"].min().to_numpy()
    assert np.all(np.diff(first_seen) >= 0)
    # one vehicle per id: seen on consecutive steps, always moving forward at road speed
    for _, track in table.groupby("vehicle"):
        assert np.all(np.diff(track["step"]) == 1)
        dx = np.diff(track["x"].to_numpy())
        assert np.all((dx > 0) & (dx < 0.1 * 45.0))
    # and sorted by step, then vehicle, as highway-env's recording
    rows = recorded["SL2015"][0]
    assert np.all(np.lexsort((rows["vehicle"], rows["step"])) == np.arange(len(rows["step"])))


def test_the_same_seed_gives_the_same_bytes_and_another_seed_other_traffic(recorded):
    rows, _ = recorded["SL2015"]
    again, _, _ = record_episode(scenario(SL2015), SL2015, 3)
    for name in RECORD_FIELDS:
        assert rows[name].tobytes() == again[name].tobytes(), name
    other, _, _ = record_episode(scenario(SL2015, duration=5.0), SL2015, 4)
    count = len(other["step"])
    assert not np.array_equal(other["world_x"], rows["world_x"][:count])


@pytest.mark.parametrize("model", ["SL2015", "LC2013"])
def test_lane_changes_run_onset_crossing_end_in_the_direction_of_the_move(recorded, model):
    table = frame(recorded[model][0])
    found = events(table)
    done = found[~found["aborted"]]
    assert len(done) >= 8, f"{model}: only {len(done)} completed lane changes"
    assert {-1, 1} <= set(done["direction"])
    assert np.all(done["crossing"] >= 0)
    assert np.all((done["onset"] < done["crossing"]) & (done["crossing"] <= done["end"]))
    at = table.set_index(["vehicle", "step"])
    for event in done.itertuples():
        start, cross, end = (at.loc[(event.vehicle, k)] for k in
                             (event.onset, event.crossing, event.end))
        assert np.sign(end["y"] - start["y"]) == event.direction  # left (+1) is +y
        assert cross["lane"] - start["lane"] == event.direction  # indices grow leftwards
        assert abs(end["target_offset"]) <= 0.1 * WIDTH
    lateral = np.diff(table["y"].to_numpy()) / 0.1
    same = (np.diff(table["vehicle"].to_numpy()) == 0)
    moving = np.abs(lateral[same]) > 1e-6
    if model == "LC2013":  # SUMO's continuous lane change: 3.5 m in 5 s at constant speed
        np.testing.assert_allclose(np.abs(lateral[same][moving]), WIDTH / 5.0, atol=1e-6)
        assert set(done["end"] - done["onset"]) == {44}  # within 0.35 m of the centre
        assert set(done["crossing"] - done["onset"]) == {24}  # SUMO moves it at the midpoint
    else:  # SL2015: lateral speed up to maxSpeedLat
        assert np.abs(lateral[same]).max() <= SL2015.max_speed_lat + 1e-6
        assert np.median(done["end"] - done["onset"]) == pytest.approx(36, abs=4)


@pytest.mark.parametrize("model", ["SL2015", "LC2013"])
def test_lateral_motion_outside_lane_changes_is_rare(recorded, model):
    """The truth misses no lateral motion: away from the events (and 2 s after them), and from
    a vehicle's first and last 6 s in view, vehicles keep their lateral position (LC2013) or
    move only a little (SL2015's own sublane moves, e.g. back to the centre after an abort)."""
    table = frame(recorded[model][0]).reset_index(drop=True)
    vehicle, step = table["vehicle"].to_numpy(), table["step"].to_numpy()
    same = np.concatenate([[False], (np.diff(vehicle) == 0) & (np.diff(step) == 1)])
    lateral = np.concatenate([[0.0], np.diff(table["y"].to_numpy()) / 0.1])
    away = same & (step - table.groupby("vehicle")["step"].transform("min").to_numpy() > 60) \
        & (table.groupby("vehicle")["step"].transform("max").to_numpy() - step > 60)
    for event in events(table).itertuples():
        away &= ~((vehicle == event.vehicle) & (step >= event.onset) & (step <= event.end + 20))
    assert away.sum() > 2000
    moving = np.abs(lateral[away]) > 0.2
    if model == "LC2013":
        assert not moving.any()
    else:
        assert moving.mean() < 0.05


# -- the lane-change intent rule, without SUMO --------------------------------------------------

def run_rule(steps, lanes=4):
    """Feed (lane, pos_lat, speed_lat, left, right) steps of one vehicle to the rule."""
    intent = LaneChangeIntent(lanes, np.full(lanes, WIDTH))
    out = []
    for lane, lat, vlat, left, right in steps:
        target, side, offset = intent.step(np.array([0]), np.array([lane]), np.array([lat]),
                                           np.array([vlat]), np.array([left]),
                                           np.array([right]))
        out.append((int(target[0]), int(side[0]), float(offset[0])))
    return out


KEEP_RIGHT = tc.LCA_RIGHT | tc.LCA_KEEPRIGHT
STAY = tc.LCA_STAY | tc.LCA_SUBLANE
UNKNOWN = tc.LCA_UNKNOWN


def test_a_blocked_creeping_change_stays_one_maneuver():
    blocked = KEEP_RIGHT | tc.LCA_BLOCKED_BY_RIGHT_FOLLOWER
    steps = [(2, 0.0, 0.0, STAY, STAY), (2, -0.01, -0.1, STAY, KEEP_RIGHT),
             (2, -0.01, 0.0, STAY, blocked), (2, -0.02, -0.1, STAY, KEEP_RIGHT),
             (2, -0.02, 0.0, STAY, blocked), (1, 1.74, -0.1, UNKNOWN, KEEP_RIGHT),
             (1, 1.6, -0.1, KEEP_RIGHT | tc.LCA_SUBLANE, KEEP_RIGHT | tc.LCA_SUBLANE)]
    out = run_rule(steps)
    assert [o[:2] for o in out] == [(2, 0), (1, -1), (1, -1), (1, -1), (1, -1), (1, 0), (1, 0)]
    assert out[1][2] == pytest.approx(-0.01 + WIDTH)  # offset from the target's centre
    assert out[5][2] == pytest.approx(1.74)


def test_a_sublane_move_or_a_reversal_is_no_lane_change_or_aborts_it():
    speed_gain_left = tc.LCA_LEFT | tc.LCA_SPEEDGAIN
    speed_gain_right = tc.LCA_RIGHT | tc.LCA_SPEEDGAIN
    sublane_left = tc.LCA_LEFT | tc.LCA_SPEEDGAIN | tc.LCA_SUBLANE
    out = run_rule([(1, 0.05, 0.1, sublane_left, STAY),  # alignment within the lane
                    (1, 0.10, 0.1, speed_gain_left, STAY),  # a lane change to the left
                    (1, 0.09, -0.1, speed_gain_left, speed_gain_right)])  # turns back right
    assert [o[:2] for o in out] == [(1, 0), (2, 1), (0, -1)]


def test_a_double_change_is_two_chained_lane_changes():
    left = tc.LCA_LEFT | tc.LCA_SPEEDGAIN
    out = run_rule([(0, 0.1, 1.0, left, STAY), (1, -1.7, 1.0, left, UNKNOWN),
                    (1, -0.05, 1.0, left, UNKNOWN), (1, 0.05, 1.0, left, UNKNOWN),
                    (2, -1.7, 1.0, left, UNKNOWN), (2, -0.5, 0.5, left | tc.LCA_SUBLANE,
                                                    UNKNOWN)])
    assert [o[:2] for o in out] == [(1, 1), (1, 0), (1, 0), (2, 1), (2, 0), (2, 0)]


def test_lc2013_unknown_state_during_the_maneuver_keeps_it():
    out = run_rule([(1, -0.07, -0.7, UNKNOWN, KEEP_RIGHT)]
                   + [(1, -0.07 * k, -0.7, UNKNOWN, UNKNOWN) for k in range(2, 25)]
                   + [(0, 1.68, -0.7, UNKNOWN, UNKNOWN), (0, 0.0, 0.0, UNKNOWN, UNKNOWN)])
    assert {o[:2] for o in out[:24]} == {(0, -1)} and out[24][:2] == (0, 0)


# -- settings ---------------------------------------------------------------------------------

def test_bad_sumo_settings_give_one_line_value_errors(tmp_path):
    cases = [
        (lambda: LaneChangeSetting("x", model="SL2016"), "SL2016"),
        (lambda: LaneChangeSetting("x", model="LC2013", lateral_resolution=0.4),
         "lateral_resolution"),
        (lambda: LaneChangeSetting("x", model="SL2015", duration=3.0), "duration"),
        (lambda: LaneChangeSetting("x", model="SL2015", max_speed_lat=0.0), "max_speed_lat"),
        (lambda: scenario(LaneChangeSetting("x", model="SL2015", lateral_resolution=4.0)),
         "4.0"),
        (lambda: scenario(LaneChangeSetting("x", model="LC2013", duration=0.05)), "0.05"),
        (lambda: SumoRoad(vtype={"laneChangeModel": "DK2008"}), "vtype.laneChangeModel"),
        (lambda: SumoRoad(points=((0.0, 0.0), (100.0, 0.0), (0.0, 1.0))), "120 degrees"),
        (lambda: SumoRoad(points=((0.0, 0.0), (150.0, 0.0))), "observed stretch"),
        (lambda: Scenario("s", (SL2015,), (NoiseLevel("w"),), simulator="sumo", sumo=ROAD,
                          env="highway-v0"), "sumo scenario"),
        (lambda: Scenario("s", (LaneChangeSetting("h", 0.6, 0.2),), (NoiseLevel("w"),),
                          simulator="sumo", sumo=ROAD), "takes a model"),
    ]
    for make, word in cases:
        with pytest.raises(ValueError) as caught:
            make()
        assert word in str(caught.value) and "\n" not in str(caught.value), str(caught.value)
    # SUMO's own schema check on the vType, in one line, and SUMO is closed again
    bad = dataclasses.replace(ROAD, vtype={"speedFactr": 1.2})
    with pytest.raises(ValueError, match="speedFactr") as caught:
        record_episode(scenario(SL2015, bad), SL2015, 0)
    assert "\n" not in str(caught.value) and not libsumo.isLoaded()
    good = dataclasses.replace(ROAD, vtype={"speedFactor": 1.1, "lcSpeedGain": 2.0})
    with running(good, SL2015, 0.1, 0, 10.0):
        libsumo.simulationStep()
    with pytest.raises(KeyError), running(ROAD, LC2013, 0.1, 0, 10.0):  # closes on errors
        raise KeyError("inside")
    assert not libsumo.isLoaded()


def test_one_simulation_at_a_time():
    with running(ROAD, LC2013, 0.1, 0, 10.0):
        with pytest.raises(RuntimeError, match="already running"), running(ROAD, LC2013, 0.1,
                                                                           0, 10.0):
            pass
        assert libsumo.isLoaded()
    assert not libsumo.isLoaded()


def test_scenario_files_load_with_the_highway_noise_and_bank():
    highway = load("highway.toml", load_toml(ROOT / "scenarios" / "highway.toml"))
    for name, model in (("sumo_sl2015", "SL2015"), ("sumo_lc2013", "LC2013")):
        path = ROOT / "scenarios" / f"{name}.toml"
        loaded = load(path, load_toml(path))
        assert loaded.scenario == name and loaded.simulator == "sumo"
        assert [s.model for s in loaded.lane_change] == [model]
        assert loaded.noise == highway.noise and loaded.bank == highway.bank
        assert loaded.sumo.lanes == 4 and loaded.sumo.flow == 3000.0
        assert name in (ROOT / "scenarios" / "README.md").read_text()
    data = load_toml(ROOT / "scenarios" / "sumo_lc2013.toml")
    data["lane_change"][0]["lc_sigma"] = 0.2
    with pytest.raises(ConfigError, match="lc_sigma"):
        load("sumo_lc2013.toml", data)


def test_the_benchmark_reports_both_ratios_with_the_machine(tmp_path):
    table = run_sumo_benchmark((15,), 2.0, tmp_path, models=("LC2013",))
    assert (tmp_path / "sumo_benchmark.csv").is_file()
    row = table.iloc[0]
    assert row["model"] == "LC2013" and row["vehicles_min"] >= 10
    assert row["sumo_x_real_time"] > row["observed_x_real_time"] > 0
    assert isinstance(row["cpu"], str) and row["cores"] >= 1
    with pytest.raises(ValueError, match="seconds"):
        run_sumo_benchmark((15,), 0.0)
