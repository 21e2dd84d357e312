"""Every risk scenario produces the taxonomy classes its file states."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd
import pytest

from behavior_id.config.loading import load_toml
from behavior_id.studies import traffic

SCENARIOS = Path(__file__).parent.parent / "scenarios"
RISK = ["cut_in_avoidable", "cut_in_inevitable", "broken_down", "parked_shoulder", "oncoming"]


def run_small(name: str, tmp_path: Path) -> traffic.Scenario:
    path = SCENARIOS / f"{name}.toml"
    scenario = traffic.load(path, load_toml(path))
    if name == "merge":  # one episode of the first setting and noise level, no calibration
        scenario = dataclasses.replace(
            scenario, lane_change=scenario.lane_change[:1], noise=scenario.noise[:1],
            bank=dataclasses.replace(scenario.bank, variants=("lane_target",), length=18.7,
                                     stiffness=8.76, damping=6.59))
    traffic.run(scenario, tmp_path, seeds=1, progress=False)
    return scenario


@pytest.mark.parametrize("name", [*RISK, "merge"])
def test_scenario_produces_its_stated_labels(name, tmp_path):
    scenario = run_small(name, tmp_path)
    assert scenario.expect, f"{name}.toml states no expected labels"
    events = pd.read_csv(tmp_path / "risk_events.csv", keep_default_na=False)
    risk_map = pd.read_csv(tmp_path / "risk_map.csv", keep_default_na=False)
    for expected in scenario.expect:
        assert expected.found_in(events, risk_map), (expected, events.to_string())
    assert pd.read_csv(tmp_path / "expectations.csv")["found"].all()
    summary = pd.read_csv(tmp_path / "risk_summary.csv", keep_default_na=False)
    assert summary["events"].sum() == len(events)


def test_bad_actor_and_expectation_values_are_rejected():
    with pytest.raises(ValueError, match="kind must be one of"):
        traffic.Actor(kind="meteor")
    with pytest.raises(ValueError, match="a cut_in actor needs lane != 0"):
        traffic.Actor(kind="cut_in", lane=0)
    with pytest.raises(ValueError, match="action must be one of"):
        traffic.ExpectedRisk("near_term", "expected", action="JUMP")


def test_an_action_expectation_needs_the_risk_map(tmp_path):
    path = SCENARIOS / "parked_shoulder.toml"
    scenario = traffic.load(path, load_toml(path))
    with pytest.raises(ValueError, match="needs tracks_seeds >= 1; got tracks_seeds = 0"):
        dataclasses.replace(scenario, tracks_seeds=0)
