"""The highway-env adapter, the observer wrapper and the traffic runner, on real traffic."""

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from behavior_id.adapters.highway.observer import RISK_COLUMNS, TRACK_COLUMNS, ManeuverObserver
from behavior_id.adapters.highway.traffic_recording import make_env, record_episode
from behavior_id.adapters.highway.vehicle_classes import lane_change_vehicle
from behavior_id.cli import main
from behavior_id.config.loading import load_toml
from behavior_id.core.risk.pair_risk import RiskSettings
from behavior_id.core.risk.risk_map import ACTIONS
from behavior_id.core.tracking.maneuver_bank import VARIANTS
from behavior_id.core.tracking.measurement_noise import NoiseModel
from behavior_id.studies import traffic

ROOT = Path(__file__).resolve().parents[1]
FAST = {"simulation_frequency": 10, "policy_frequency": 10}


@pytest.fixture(scope="module")
def highway_rows() -> pd.DataFrame:
    env = make_env("highway-v0", {"lanes_count": 4, "vehicles_count": 30},
                   {**FAST, "other_vehicles_type": lane_change_vehicle(0.6, 0.2)})
    return pd.DataFrame(record_episode(env, 1, 250, 200.0)[0])


def test_road_frame_is_iso_8855(highway_rows):
    """highway-env's lane k lies at world y = 4k (y right); in the road frame it is y = -4k.

    The recorded world frame is ISO 8855 too (highway-env's y flipped), and on a straight road
    the road frame is that world frame exactly.
    """
    rows = highway_rows
    centred = rows[(rows["side"] == 0) & (rows["target_offset"].abs() < 0.05)]
    np.testing.assert_allclose(centred["y"], -4.0 * centred["lane"], atol=0.06)
    np.testing.assert_array_equal(rows["y"], rows["world_y"])
    np.testing.assert_array_equal(rows["x"], rows["world_x"])


def test_right_lane_change_moves_towards_minus_y(highway_rows):
    rows = highway_rows.sort_values(["vehicle", "step"])
    events = traffic.events_of(rows, 4.0, 0)
    done = events[~events["aborted"]]
    assert len(done) >= 2 and set(done["direction"]) <= {-1, 1}
    indexed = rows.set_index(["vehicle", "step"])
    for event in done.itertuples():
        dy = indexed.loc[(event.vehicle, event.end), "y"] - indexed.loc[(event.vehicle,
                                                                           event.onset), "y"]
        assert np.sign(dy) == event.direction  # right (-1) moves towards -y
        lanes = (indexed.loc[(event.vehicle, event.end), "lane"],
                 indexed.loc[(event.vehicle, event.onset), "lane"])
        assert (lanes[0] - lanes[1]) == -event.direction  # highway-env indices grow rightwards


def test_two_way_road_shares_one_frame_and_oncoming_traffic_drives_at_negative_vx():
    """two-way-v0: lane 0 (world y = 0) carries oncoming traffic, the ego drives at y = 4."""
    from behavior_id.adapters.highway.lanes import (
        direction,
        ego_velocity,
        lane_map,
        lane_truth,
        world_iso,
    )

    env = gym.make("two-way-v0", config=FAST)
    env.reset(seed=0)
    road = env.unwrapped.road
    lanes = lane_map(road.network)
    assert sorted((lane.centre[0], lane.direction) for lane in lanes.lanes) == [
        (-4.0, 1), (0.0, -1), (0.0, 1)]
    seen = set()
    for vehicle in road.vehicles:
        x, y = lanes.to_road(world_iso(vehicle.position)[None])[0]
        np.testing.assert_allclose([x, y], [vehicle.position[0], -vehicle.position[1]],
                                   atol=1e-9)
        vx, _ = ego_velocity(lanes, vehicle)
        sign = direction(road.network, vehicle)
        assert sign == (-1 if vehicle.lane_index[:2] == ("b", "a") else 1)
        np.testing.assert_allclose(vx, sign * vehicle.speed, rtol=1e-12)
        seen.add(sign)
    assert seen == {-1, 1}
    # an oncoming vehicle steering towards the ego's side (world +y) moves right: side -1
    oncoming = next(v for v in road.vehicles if v.lane_index[:2] == ("b", "a"))
    from highway_env.road.lane import StraightLane

    road.network.add_lane("b", "a", StraightLane([800.0, 4.0], [0.0, 4.0]))
    oncoming.target_lane_index = ("b", "a", 1)
    _, _, side, offset = lane_truth(road.network, oncoming)
    assert side == -1
    np.testing.assert_allclose(offset, -oncoming.position[1] + 4.0, atol=1e-9)


def test_slow_lane_change_class_lasts_longer():
    rows = {}
    for name, taus in {"fast": (0.6, 0.2), "slow": (3.0, 1.0)}.items():
        env = make_env("highway-v0", {"vehicles_count": 40},
                       {**FAST, "other_vehicles_type": lane_change_vehicle(*taus)})
        recorded = pd.DataFrame(record_episode(env, 0, 300, 300.0)[0])
        events = traffic.events_of(recorded.sort_values(["vehicle", "step"]), 4.0, 0)
        done = events[~events["aborted"]]
        rows[name] = np.median(done["end"] - done["onset"]) / 10
    assert rows["fast"] < 2.0 < 4.0 < rows["slow"]


def test_unknown_env_config_key_is_rejected():
    with pytest.raises(ValueError, match="unknown highway-env key 'lanes_cont'"):
        make_env("highway-v0", {"lanes_cont": 3})
    with pytest.raises(ValueError, match="'highway-v9' is not a registered highway-env"):
        make_env("highway-v9", {})


@pytest.mark.parametrize("env_id", ["highway-v0", "merge-v0"])
def test_observer_tracks_vehicles_and_is_deterministic(env_id):
    def run(noise):
        env = ManeuverObserver(gym.make(env_id, config=FAST), noise=NoiseModel(noise))
        _, info = env.reset(seed=4)
        tables, positions = [pd.DataFrame(info["tracks"])], []
        for _ in range(20):
            _, _, term, trunc, info = env.step(1)
            tables.append(pd.DataFrame(info["tracks"]))
            positions.append(np.array([v.position for v in env.unwrapped.road.vehicles]))
            if term or trunc:
                break
        return tables, positions

    first, traffic_a = run(0.05)
    again, _ = run(0.05)
    _, traffic_b = run(0.5)
    assert list(first[-1].columns) == TRACK_COLUMNS and len(first[-1]) > 0
    for a, b in zip(first, again, strict=True):
        pd.testing.assert_frame_equal(a, b)
    # the noise has its own generator: the traffic is the same at every noise level
    for a, b in zip(traffic_a, traffic_b, strict=True):
        np.testing.assert_array_equal(a, b)
    weights = first[-1][["p_straight", "p_left", "p_right"]].to_numpy()
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-12)
    # world coordinates of the estimates lie within the noise of the true positions
    env = ManeuverObserver(gym.make(env_id, config=FAST), noise=NoiseModel(0.05))
    _, info = env.reset(seed=4)
    for _ in range(10):
        _, _, _, _, info = env.step(1)
    truth = {ids: v.position for v, ids in ((v, env._ids.of(v))
                                            for v in env.unwrapped.road.vehicles)}
    tracks = pd.DataFrame(info["tracks"])
    for row in tracks.itertuples():
        np.testing.assert_allclose([row.world_x, row.world_y], truth[row.vehicle_id], atol=0.5)


@pytest.mark.parametrize("env_id", ["highway-v0", "merge-v0"])
def test_observer_with_risk_reports_every_track_and_the_risk_map(env_id):
    env = ManeuverObserver(gym.make(env_id, config=FAST), noise=NoiseModel(0.05),
                           risk=RiskSettings(step=0.5))
    _, info = env.reset(seed=2)
    for _ in range(15):
        _, _, term, trunc, info = env.step(1)
        if term or trunc:
            break
    risk = pd.DataFrame(info["tracks"])
    assert list(risk.columns) == TRACK_COLUMNS + RISK_COLUMNS
    assert risk["p_collision"].between(0, 1).all()
    assert set(risk["horizon"]) <= {"near_term", "long_horizon", "none"}
    risk_map = pd.DataFrame(info["risk_map"])
    assert list(risk_map["action"]) == list(ACTIONS)
    assert risk_map["p_collision"].between(0, 1).all()


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"sensor_range": -5.0}, "sensor_range must be a finite number > 0; got -5.0"),
    ({"risk": {"horizon": 5.0}}, "risk must be a RiskSettings; got"),
    ({"shape": 25.0}, "shape must be a LaneChangeShape; got 25.0"),
    ({"noise": 0.05}, "noise must be a NoiseModel; got 0.05"),
])
def test_observer_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ManeuverObserver(gym.make("highway-v0"), **kwargs)


def test_observer_rejects_non_highway_env():
    with pytest.raises(ValueError, match="env must be a highway-env environment"):
        ManeuverObserver(gym.make("CartPole-v1"))


SMALL = """
scenario = "tiny"
env = "highway-v0"
seeds = 1
duration = 8.0
calibration_seeds = 1
[env_config]
vehicles_count = 20
[[lane_change]]
name = "fast"
tau_lateral = 0.6
tau_heading = 0.2
[[noise]]
name = "white_5cm"
white_std = 0.05
[[noise]]
name = "white_20cm"
white_std = 0.2
[bank]
length = 25.0
stiffness = 1.7
damping = 2.3
"""


def test_runner_writes_tables_deterministically(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(SMALL)
    for out in ("a", "b"):
        assert main(["run", str(path), "--out", str(tmp_path / out), "--no-progress"]) == 0
    for name in ("events.csv", "summary.csv", "tracks.csv", "confusion.csv", "risk_events.csv",
                 "risk_summary.csv", "risk_map.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert (tmp_path / "a" / "variants.png").read_bytes()[:4] == b"\x89PNG"
    summary = pd.read_csv(tmp_path / "a" / "summary.csv")
    assert set(summary["variant"]) == set(VARIANTS)
    assert (summary["position_rmse_m"] > 0).all()
    table = (tmp_path / "a" / "summary.md").read_text().splitlines()
    every = summary[summary["maneuver"] == "all"]
    assert len(table) == 2 + len(every)
    first = every.iloc[0]
    assert table[2].startswith(f"| {first['setting']} | {first['noise']} | {first['truth']} | "
                               f"{first['variant']} | {int(first['events'])} |")
    assert set(summary["truth"]) == {"intent", "positions"}  # both truths, each variant
    assert set(summary["noise"]) == {"white_5cm", "white_20cm"}
    tracks = pd.read_csv(tmp_path / "a" / "tracks.csv")
    assert {"vehicle_id", "p_left", "true_state"} <= set(tracks.columns)
    events = pd.read_csv(tmp_path / "a" / "events.csv")
    required = {"scenario", "seed", "vehicle_id", "maneuver", "onset_s", "crossing_s", "end_s",
                "detected_s", "latency_s", "before_crossing", "predicted"}
    assert required <= set(events.columns)


@pytest.mark.parametrize(("edit", "match"), [
    (("vehicles_count = 20", "vehicles_cont = 20"), "unknown highway-env key 'vehicles_cont'"),
    (("seeds = 1", "sedes = 1"), "unknown key 'sedes'"),
    (("white_std = 0.2", "white_std = -0.2"), "white_std must be >= 0"),
    (("length = 25.0", "length = 25.0\nvariants = ['magic']"), "unknown variant 'magic'"),
    (("tau_heading = 0.2", "tau_heading = 0.0"), "tau_heading must be > 0"),
])
def test_bad_scenario_file_gives_one_line_error(tmp_path, capsys, edit, match):
    path = tmp_path / "bad.toml"
    path.write_text(SMALL.replace(*edit))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1


def test_shipped_scenarios_load():
    for name in ("highway", "highway_dense", "merge"):
        path = ROOT / "scenarios" / f"{name}.toml"
        scenario = traffic.load(path, load_toml(path))
        assert {s.name for s in scenario.lane_change} == {"fast", "realistic"}
        assert scenario.noise[0].white_std == 0.05


def test_position_error_counts_the_rows_after_each_tracks_warm_up():
    """Estimates 0.3 m ahead and 0.4 m right of the truth after the warm-up: RMSE 0.5 m."""
    scenario = traffic.Scenario(scenario="t", env="highway-v0",
                                lane_change=(traffic.LaneChangeSetting("f", 0.6, 0.2),),
                                noise=(traffic.NoiseLevel("n"),), warmup=1.0)
    rows = []
    for vehicle, first in ((0, 0), (1, 5)):
        for step in range(first, 30):
            rows.append({"vehicle": vehicle, "step": step, "side": 0, "target_offset": 0.0,
                         "x": 25.0 * step / 10, "y": 4.0 * vehicle})
    truth = pd.DataFrame(rows)
    warm = truth["step"] - truth.groupby("vehicle")["step"].transform("min") < 10
    estimates = truth[["vehicle", "step"]].assign(
        p_straight=1.0, p_left=0.0, p_right=0.0,
        x_est=truth["x"] + np.where(warm, 100.0, 0.3),
        y_est=truth["y"] - np.where(warm, 100.0, 0.4), vx_est=25.0, vy_est=0.0)
    events = pd.DataFrame(columns=["vehicle", "onset", "end", "crossing", "direction",
                                   "aborted"])
    _, counts, _, _ = traffic.evaluate(scenario, events, estimates, truth, 4.0)
    assert counts["position_n"] == (30 - 10) + (25 - 10)
    np.testing.assert_allclose(np.sqrt(counts["position_sq_err"] / counts["position_n"]), 0.5,
                               rtol=1e-12)
    assert counts["alarms"] == 0


def test_a_scenario_whose_variants_omit_lane_target_runs_as_the_user_runs_it(tmp_path):
    """No lane_target among the variants: its main variant is the last one (it was a
    ``KeyError: 'step'``); ``behavior-id run`` as a process."""
    path = tmp_path / "paper_only.toml"
    path.write_text(SMALL.replace("duration = 8.0", "duration = 3.0").replace(
        "length = 25.0", 'length = 25.0\nvariants = ["paper", "floor"]'))
    done = subprocess.run([sys.executable, "-m", "behavior_id.cli", "run", str(path), "--out",
                           str(tmp_path / "o"), "--no-progress"], capture_output=True,
                          text=True, check=False)
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(tmp_path / "o" / "summary.csv")
    assert set(summary["variant"]) == {"paper", "floor"}
    assert len(pd.read_csv(tmp_path / "o" / "tracks.csv")) > 0  # the main variant's, floor's


def test_a_named_main_variant_must_be_among_the_variants(tmp_path, capsys):
    path = tmp_path / "bad_main.toml"
    path.write_text(SMALL.replace("length = 25.0", 'length = 25.0\nvariants = ["paper"]\n'
                                                   'main = "lane_target"'))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "main = 'lane_target' must be one of variants ['paper']" in capsys.readouterr().err


def test_merge_lane_map_has_the_ramp_bend_into_the_main_road():
    """merge-v0: the reference is the main road (the road frame is highway-env's (x, -y)); the
    on-ramp is one lane from y = -14.5 through the S-curve to y = -8, ending at x = 310."""
    from behavior_id.adapters.highway.lanes import lane_map

    env = gym.make("merge-v0")
    env.reset(seed=0)
    lanes = lane_map(env.unwrapped.road.network)
    np.testing.assert_array_equal(lanes.reference.points, [[0.0, 0.0], [230.0, 0.0],
                                                           [310.0, 0.0], [460.0, 0.0]])
    constant = sorted(lane.centre[0] for lane in lanes.lanes if lane.constant)
    assert constant == [-4.0, 0.0]
    ramp = next(lane for lane in lanes.lanes if not lane.constant)
    assert ramp.end == 310.0
    s = np.array([100.0, 150.0, 190.0, 230.0, 300.0])
    centre, _, slope, bend = ramp.at(s)
    np.testing.assert_allclose(centre, [-14.5, -14.5, -11.25, -8.0, -8.0], atol=2e-3)
    # the sine's slope peaks mid-curve: A pi / L = 3.25 pi / 80
    np.testing.assert_allclose(slope[2], 3.25 * np.pi / 80, rtol=1e-3)
    # it curves up (to the left) into the curve, down out of it
    assert abs(bend[2]) < 1e-3 and bend[1] > 0 and np.all(slope[[0, 4]] == 0)
    env.close()
