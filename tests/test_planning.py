"""``behavior-id plan`` and ``behavior-id render``: tables, statistics, determinism, a GIF."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image
from scipy import stats

from behavior_id.cli import main
from behavior_id.config.loading import ConfigError, load_toml
from behavior_id.studies import episode_video, planning, traffic

ROOT = Path(__file__).resolve().parents[1]


def short(name: str, seconds: float) -> traffic.Scenario:
    path = ROOT / "scenarios" / f"{name}.toml"
    return dataclasses.replace(traffic.load(path, load_toml(path)), duration=seconds)


@pytest.fixture(autouse=True)
def _offscreen(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


def test_plan_tables_do_not_depend_on_the_number_of_workers(tmp_path):
    scenario = short("cut_in_avoidable", 1.5)
    one = planning.run(scenario, tmp_path / "one", 2, workers=1, progress=False)
    two = planning.run(scenario, tmp_path / "two", 2, workers=2, progress=False)
    pd.testing.assert_frame_equal(one, two)
    for name in ("plan_episodes.csv", "plan_summary.csv", "plan_summary.md"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    episodes = pd.read_csv(tmp_path / "one" / "plan_episodes.csv")
    assert list(episodes["policy"]) == [p for p in planning.POLICIES for _ in range(2)]
    assert episodes["duration_s"].le(1.5 + 1e-9).all()
    assert (tmp_path / "one" / "plan.png").stat().st_size > 0


def test_a_restarted_plan_skips_its_finished_episodes(tmp_path, monkeypatch):
    scenario = short("cut_in_avoidable", 1.0)
    planning.run(scenario, tmp_path, 2, policies=["idle", "random"], progress=False)
    first = (tmp_path / "plan_episodes.csv").read_bytes()
    cells = sorted((tmp_path / ".plan_cells").glob("*.json"))
    assert len(cells) == 4
    cells[0].unlink()  # as if killed before this episode finished
    calls = []
    original = planning.run_episode
    monkeypatch.setattr(planning, "run_episode", lambda cell: calls.append(cell) or
                        original(cell))
    planning.run(scenario, tmp_path, 2, policies=["idle", "random"], progress=False)
    assert len(calls) == 1
    assert (tmp_path / "plan_episodes.csv").read_bytes() == first


def test_summary_statistics_against_closed_forms():
    crashed = {"mmae": [False] * 18 + [True] * 2, "idle": [False] * 10 + [True] * 10}
    rows = [{"policy": p, "seed": i, "crashed": c, "mean_speed_mps": 20.0 + i % 3,
             "lane_changes": i % 2, "duration_s": 40.0}
            for p, values in crashed.items() for i, c in enumerate(values)]
    summary = planning.summarize(pd.DataFrame(rows)).set_index("policy")
    # Wilson interval: (k + z^2/2 +- z sqrt(k (n-k)/n + z^2/4)) / (n + z^2)
    z, n, k = stats.norm.ppf(0.975), 20, 2
    centre, half = k + z * z / 2, z * math.sqrt(k * (n - k) / n + z * z / 4)
    assert summary.loc["mmae", "crash_rate"] == pytest.approx(0.1)
    assert summary.loc["mmae", "crash_rate_low"] == pytest.approx((centre - half) / (n + z * z))
    assert summary.loc["mmae", "crash_rate_high"] == pytest.approx((centre + half) / (n + z * z))
    # paired on the seeds: both crash on seeds 18-19, only idle on 10-17; McNemar's exact
    # one-sided p-value is P(B <= 0) for B ~ Binomial(8, 1/2)
    assert summary.loc["idle", ["only_mmae_crashed", "only_policy_crashed"]].tolist() == [0, 8]
    assert summary.loc["idle", "p_mmae_crashes_less"] == pytest.approx(0.5 ** 8)
    assert summary.loc["idle", "mmae_minus_policy"] == pytest.approx(0.1 - 0.5)
    assert (summary.loc["idle", "mmae_minus_policy_low"] < -0.4
            < summary.loc["idle", "mmae_minus_policy_high"] < 0)
    speeds = np.array([20.0 + i % 3 for i in range(20)])
    low = speeds.mean() - stats.t.ppf(0.975, 19) * speeds.std(ddof=1) / math.sqrt(20)
    assert summary.loc["mmae", "mean_speed_mps_low"] == pytest.approx(low)
    assert "| mmae | 20 | 10 % [" in planning.markdown(summary.reset_index())


def test_plan_rejects_unknown_names(tmp_path):
    scenario = short("cut_in_avoidable", 1.0)
    with pytest.raises(ConfigError, match="unknown policy 'greedy'"):
        planning.run(scenario, tmp_path, 1, policies=["greedy"], progress=False)
    with pytest.raises(ConfigError, match="unknown noise level 'loud'"):
        planning.run(scenario, tmp_path, 1, noise="loud", progress=False)


def test_render_writes_a_gif_of_non_blank_frames(tmp_path):
    path = episode_video.render(short("cut_in_avoidable", 1.0), tmp_path / "episode.gif")
    image = Image.open(path)
    assert image.n_frames == 11  # the reset and ten steps
    image.seek(5)
    frame = np.asarray(image.convert("RGB"))
    assert frame.shape == (200, 900, 3) and frame.std() > 10


def test_cli_render_and_plan_errors_are_one_line(tmp_path, capsys):
    assert main(["render", str(ROOT / "scenarios" / "oncoming.toml"), "--out",
                 str(tmp_path / "x.png")]) == 2
    assert "--out must name a .gif file" in capsys.readouterr().err
    assert main(["plan", str(ROOT / "experiments" / "paper_stage1.toml")]) == 2
    assert "plan takes a scenario file" in capsys.readouterr().err


def test_a_planner_crash_is_traced_into_the_crash_table(tmp_path, monkeypatch):
    from behavior_id.core.risk import risk_aware_planner
    from behavior_id.studies.crash_trace import CAUSES

    # a planner that keeps its lane whatever the risk map says meets the scripted cut-in
    monkeypatch.setattr(risk_aware_planner, "choose_action", lambda *args, **kw: 1)
    planning.run(short("cut_in_avoidable", 8.0), tmp_path, 1, policies=["mmae", "idle"],
                 progress=False)
    episodes = pd.read_csv(tmp_path / "plan_episodes.csv")
    assert episodes["crashed"].tolist() == [True, True]
    crashes = pd.read_csv(tmp_path / "plan_crashes.csv")
    assert crashes["policy"].tolist() == ["mmae"]  # idle does not plan: not traced
    crash = crashes.iloc[0]
    assert crash["action_1s"] == crash["action_3s"] == "IDLE"
    assert crash["other_id"] >= 0 and crash["cause"] in CAUSES
    assert abs(crash["dx_m"]) < 10 and abs(crash["dy_m"]) < 4
    # the cut-in came from the left lane, and the bank saw it coming
    assert crash["other_changed_lane"] and crash["other_dy_m_3s"] > 2.0
    assert crash["p_other_maneuver_1s"] > 0.5 and crash["cause"] == "cut_in_not_avoided"
    assert crash["horizon_1s"] == "near_term"
    assert f"| {crash['cause']} | 1 |" in (tmp_path / "plan_crashes.md").read_text()
    assert (tmp_path / "plan_crashes.png").stat().st_size > 0
