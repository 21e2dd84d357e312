"""The planner's environment: registration, gymnasium's checker, determinism, bad arguments."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from gymnasium.utils.env_checker import check_env

import behavior_id  # noqa: F401 - registers behavior_id/*
from behavior_id.adapters.highway.observer import RISK_COLUMNS, TRACK_COLUMNS
from behavior_id.adapters.highway.registration import HIGHWAY_ENVS
from behavior_id.core.risk.risk_map import ACTIONS

FAST = {"simulation_frequency": 10, "policy_frequency": 10}


@pytest.fixture(autouse=True)
def _offscreen(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


@pytest.mark.parametrize("name", HIGHWAY_ENVS)
def test_check_env_passes_with_no_warnings(name):
    env = gym.make(f"behavior_id/{name}", config=FAST)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning of the checker fails the test
        check_env(env.unwrapped)  # also renders every declared render mode
    env.close()


def run(seed, actions, **kwargs):
    env = gym.make("behavior_id/highway-v0", config={**FAST, "vehicles_count": 20}, **kwargs)
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for action in actions:
        obs, _, term, trunc, info = env.step(action)
        out.append((obs, info))
        if term or trunc:
            break
    env.close()
    return out


def flat(obs):
    return np.concatenate([np.ravel(v).astype(float) for v in
                           (obs["original"], *obs["vehicles"].values(),
                            *obs["risk_map"].values(), obs["action_mask"])])


def test_seeded_runs_are_deterministic_and_the_observation_is_what_it_says():
    actions = [1, 3, 1, 0, 1, 4, 1, 1]
    a, b = run(3, actions), run(3, actions)
    for (obs_a, info_a), (obs_b, info_b) in zip(a, b, strict=True):
        np.testing.assert_array_equal(flat(obs_a), flat(obs_b))
        pd.testing.assert_frame_equal(pd.DataFrame(info_a["tracks"]),
                                      pd.DataFrame(info_b["tracks"]))
    obs, info = a[-1]
    tracks = pd.DataFrame(info["tracks"])
    assert list(tracks.columns) == TRACK_COLUMNS + RISK_COLUMNS
    vehicles = obs["vehicles"]
    present = vehicles["present"].astype(bool)
    assert present.sum() == min(5, len(tracks))
    np.testing.assert_allclose(vehicles["behavior"][present].sum(axis=1), 1.0, atol=1e-12)
    # rows are the nearest tracks, nearest first, relative to the ego
    distance = np.hypot(vehicles["state"][present, 0], vehicles["state"][present, 2])
    assert np.all(np.diff(distance) >= 0)
    # the risk map is the observer's table
    risk_map = pd.DataFrame(info["risk_map"])
    assert list(risk_map["action"]) == list(ACTIONS)
    np.testing.assert_allclose(obs["risk_map"]["p_collision"], risk_map["p_collision"])


def test_the_noise_level_does_not_change_the_traffic():
    actions = [1] * 6
    low, high = run(5, actions, noise_std=0.01), run(5, actions, noise_std=0.5)
    for (obs_low, _), (obs_high, _) in zip(low, high, strict=True):
        np.testing.assert_array_equal(obs_low["original"], obs_high["original"])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"k_nearest": 0}, "k_nearest must be an integer >= 1; got 0"),
    ({"render_mode": "human"}, "render_mode must be None or 'rgb_array'; got 'human'"),
    ({"risk": {"horizon": -1.0}}, "horizon must be a finite number > 0; got -1.0"),
    ({"config": {"lanes_cont": 3}}, "unknown highway-env key 'lanes_cont'"),
    ({"noise_std": -0.1}, "white_std must be >= 0; got -0.1"),
    ({"env_id": "CartPole-v1"}, "'CartPole-v1' is not a registered highway-env environment"),
    ({"config": {"action": {"type": "DiscreteMetaAction", "lateral": False}}},
     "the risk map needs highway-env's DiscreteMetaAction with all of"),
])
def test_bad_arguments_name_the_value(kwargs, match):
    from behavior_id.adapters.highway.planner_env import BehaviorEnv

    with pytest.raises(ValueError, match=match):
        BehaviorEnv(**kwargs)


def test_frames_are_not_blank_under_the_dummy_video_driver():
    env = gym.make("behavior_id/highway-v0", config=FAST, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(1)
    frame = env.render()
    env.close()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10  # the road, the vehicles and the legend, not one flat colour


def test_the_planner_quick_start_runs_and_is_at_most_15_lines():
    from pathlib import Path

    section = (Path(__file__).resolve().parents[1] / "docs" / "planners.md").read_text()
    code = section[section.index("```python") + len("```python"):section.index("```\n", 10)]
    assert len(code.strip().splitlines()) <= 15
    exec(compile(code.replace("range(100)", "range(5)"), "docs/planners.md", "exec"), {})


def test_equal_speeds_at_reset_read_no_collision_course():
    """At reset highway-env's vehicles all drive 25 m/s; the estimates' rounding gave
    ttc_s and time_to_react_s of 1e16 for some of them (seed 0: three of nine)."""
    env = gym.make("behavior_id/highway-v0", config={"vehicles_count": 20})
    _, info = env.reset(seed=0)
    tracks = pd.DataFrame(info["tracks"])
    ego_vx = env.unwrapped.observer.ego_state[1]
    env.close()
    level = np.abs(tracks["vx"] - ego_vx) < 1e-6
    assert level.sum() >= 3
    assert np.isinf(tracks.loc[level, "ttc_s"]).all()
    assert np.isinf(tracks.loc[level, "time_to_react_s"]).all()
    finite = tracks[["ttc_s", "time_to_react_s"]].to_numpy()
    assert (finite[np.isfinite(finite)] < 1e6).all()


def test_risk_keywords_are_loaded_strictly_at_construction():
    from behavior_id.adapters.highway.planner_env import BehaviorEnv
    from behavior_id.core.risk.risk_map import EgoLimits

    with pytest.raises(ValueError, match=r"risk\.limits: unknown key 'max_brakin'"):
        gym.make("behavior_id/highway-v0", risk={"limits": {"max_brakin": 5.0}})
    with pytest.raises(ValueError, match=r"risk\.limits\.max_braking = 'hard': expected float"):
        BehaviorEnv(risk={"limits": {"max_braking": "hard"}})
    with pytest.raises(ValueError, match="bank: unknown key 'wieght_floor'"):
        BehaviorEnv(bank={"wieght_floor": 0.1})
    env = gym.make("behavior_id/highway-v0", config=FAST, risk={"limits": {"max_braking": 5.0}})
    env.reset(seed=0)  # before the fix: AttributeError, a dict has no max_braking
    env.step(1)
    assert env.unwrapped.risk_settings.limits == EgoLimits(max_braking=5.0)
    env.close()


@pytest.mark.parametrize("action", [7, -1, 1.5, "IDLE", None])
def test_an_action_outside_the_action_space_names_it(action):
    env = gym.make("behavior_id/highway-v0", config=FAST)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be in the action space Discrete\(5\) "
                                         r"\(0 \.\. 4: LANE_LEFT, IDLE, LANE_RIGHT, FASTER, "
                                         r"SLOWER\); got"):
        env.step(action)
    env.step(np.int64(1))  # numpy integers are actions
    env.close()


def test_the_registered_ids_step_at_10_hz_unless_told():
    env = gym.make("behavior_id/highway-v0")
    env.reset(seed=0)
    highway = env.unwrapped.highway
    assert highway.config["policy_frequency"] == highway.config["simulation_frequency"] == 10
    assert env.unwrapped.observer.dt == 0.1
    env.step(1)
    assert highway.time == pytest.approx(0.1)
    env.close()
    own = gym.make("behavior_id/highway-v0", frequency=None)
    assert own.unwrapped.highway.config["policy_frequency"] == 1  # highway-env's default
    asked = gym.make("behavior_id/merge-v0", config={"policy_frequency": 5})
    assert asked.unwrapped.highway.config["policy_frequency"] == 5
    with pytest.raises(ValueError, match="frequency must be None or a finite number > 0"):
        gym.make("behavior_id/two-way-v0", frequency=0)


def test_rendering_prints_no_video_driver_noise():
    """Without SDL_VIDEODRIVER, SDL probed Wayland, which printed "XDG_RUNTIME_DIR is invalid
    or not set" for every rendered environment; frames are offscreen and need no display."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("SDL_VIDEODRIVER",
                                                           "XDG_RUNTIME_DIR")}
    code = ("import gymnasium as gym, behavior_id, os\n"
            "env = gym.make('behavior_id/highway-v0', render_mode='rgb_array',\n"
            "               config={'vehicles_count': 5})\n"
            "env.reset(seed=0)\n"
            "frame = env.render()\n"
            "assert frame.std() > 10 and 'SDL_VIDEODRIVER' not in os.environ\n")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert "XDG_RUNTIME_DIR" not in done.stderr


def test_the_idm_mobil_ego_drives_itself_whatever_the_meta_action():
    from behavior_id.adapters.highway.traffic_recording import ego_drives_itself
    from behavior_id.adapters.highway.vehicle_classes import IDMEgo

    paths = []
    for action in (3, 4):  # FASTER, SLOWER: ignored by the IDM/MOBIL driver
        env = gym.make("behavior_id/highway-v0", config={**FAST, "vehicles_count": 10})
        obs, _ = env.reset(seed=3)
        ego_drives_itself(env.unwrapped.highway, 30.0)
        ego = env.unwrapped.highway.vehicle
        assert isinstance(ego, IDMEgo) and ego.target_speed == 30.0
        path = []
        for _ in range(20):
            obs, *_ = env.step(action)
            assert obs["action_mask"][1] == 1  # the mask still lists the meta-actions
            path.append(ego.position.copy())
        paths.append(np.array(path))
        env.close()
    np.testing.assert_array_equal(paths[0], paths[1])
    assert paths[0][-1, 0] > paths[0][0, 0]


def test_the_constant_velocity_filter_predicts_with_a_bank_of_its_own():
    env = gym.make("behavior_id/highway-v0", config={**FAST, "vehicles_count": 10},
                   risk={"prediction": "constant_velocity_filter"})
    env.reset(seed=1)
    observer = env.unwrapped.observer
    calls = []
    step = observer.assessor.step
    observer.assessor.step = lambda ids, bank, *args: calls.append((bank, args[-1])) or step(
        ids, bank, *args)
    for _ in range(10):
        obs, *_ = env.step(1)
    # the others are predicted with the filter; the ego's candidates keep the main bank's noise
    assert all(bank is observer.risk_tracks.bank for bank, _ in calls)
    assert all(np.array_equal(q, observer.tracks.bank.Q[0]) for _, q in calls)
    assert not np.array_equal(observer.risk_tracks.bank.Q[0], observer.tracks.bank.Q[0])
    cv, main = observer.risk_tracks, observer.tracks
    assert cv is not main and cv.bank.n_models == 1 and main.bank.n_models > 1
    np.testing.assert_array_equal(cv.ids, main.ids)
    assert np.all(cv.bank.maneuver_weights[:, 0] == 1.0)  # every track straight
    assert obs["risk_map"]["p_collision"].shape == (5,)
    env.close()


def test_without_the_ego_controller_the_candidates_are_the_constant_rate_ones():
    """``ego_controller=False`` is the risk map before the planner's crash traces."""
    for controller in (True, False):
        env = gym.make("behavior_id/highway-v0", config={**FAST, "vehicles_count": 10},
                       risk={"ego_controller": controller})
        env.reset(seed=2)
        assessor, calls = env.unwrapped.observer.assessor, []
        step = assessor.step
        assessor.step = lambda *args, step=step, calls=calls: calls.append(args) or step(*args)
        for _ in range(5):
            env.step(3)  # FASTER
        # ego_targets, ego_lane: the meta-action ego's target speeds and lane, or none
        targets, lane = calls[-1][4], calls[-1][5]
        if controller:
            ego = env.unwrapped.highway.vehicle
            assert targets[ACTIONS.index("IDLE")] == ego.target_speed
            assert targets[ACTIONS.index("FASTER")] >= ego.target_speed
            assert lane is not None
        else:
            assert targets is None and lane is None
        assert env.unwrapped.observer.risk_settings.ego_controller is controller
        env.close()
    with pytest.raises(ValueError, match="ego_controller"):
        gym.make("behavior_id/highway-v0", risk={"ego_controller": "yes"})
