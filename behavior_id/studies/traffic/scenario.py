"""The traffic scenario file (``scenarios/*.toml``): its schema, validated on load.

Unknown keys, in the testbed's tables and in ``[env_config]`` alike, are errors (the
strict loading of :mod:`behavior_id.config_loading`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from behavior_id.config_loading import build_from_file
from behavior_id.core.detection import DEFAULT_THRESHOLD
from behavior_id.core.maneuver_bank import ManeuverBankConfig
from behavior_id.core.measurement_noise import NoiseModel
from behavior_id.core.pair_risk import RiskSettings
from behavior_id.core.risk_map import ACTIONS


@dataclass(frozen=True)
class LaneChangeSetting:
    """A lane-change duration setting of the other vehicles.

    Attributes:
        name: Name used in the tables (e.g. ``fast``, ``realistic``).
        tau_lateral: Lateral position time constant [s] (highway-env's default is 0.6).
        tau_heading: Heading time constant [s] (highway-env's default is 0.2).
    """

    name: str
    tau_lateral: float
    tau_heading: float

    def __post_init__(self) -> None:
        for name in ("tau_lateral", "tau_heading"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)!r}")


EGO_DRIVERS = ("idm", "idle")
ACTOR_KINDS = ("cut_in", "stopped", "parked", "oncoming")


@dataclass(frozen=True)
class Actor:
    """A scripted vehicle (:mod:`behavior_id.adapters.scripted_actors`).

    Attributes:
        kind: ``cut_in``, ``stopped`` (broken down in a travel lane), ``parked`` (on the
            shoulder) or ``oncoming`` (driving the other way on a two-way road).
        lane: Lanes to the ego's left (+) or right (-) where it is placed (not for parked).
        ahead: Distance ahead of the ego [m].
        speed: Initial and target speed [m/s] (a cut-in's or an oncoming vehicle's).
        at: Time at which a cut-in steers into the ego's lane, or an oncoming vehicle crosses
            the divider into it [s].
    """

    kind: str
    lane: int = 0
    ahead: float = 50.0
    speed: float = 20.0
    at: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ACTOR_KINDS:
            raise ValueError(f"kind must be one of {ACTOR_KINDS}; got {self.kind!r}")
        if self.kind in ("cut_in", "oncoming") and self.lane == 0:
            raise ValueError(f"a {self.kind} actor needs lane != 0 (it starts beside the ego)")
        if not self.speed >= 0 or not self.at >= 0:
            raise ValueError(f"speed and at must be >= 0; got {self.speed!r}, {self.at!r}")


@dataclass(frozen=True)
class ExpectedRisk:
    """A risk class a scenario must produce (tested).

    Without ``action``: at least one risk event of this class (the ego's own maneuver against
    another vehicle). With ``action``: at least one step of ``risk_map.csv`` at which that
    candidate maneuver of the ego carries this horizon and expectation.

    Attributes:
        horizon: ``near_term`` or ``long_horizon``.
        expectation: ``expected`` or ``unexpected``.
        at_fault: ``other`` or ``ego``; empty: either.
        avoidability: ``avoidable`` or ``inevitable`` (near-term only); empty: either.
        action: A candidate of the risk map (``LANE_LEFT``, ``IDLE``, ...), or empty.
    """

    horizon: str
    expectation: str
    at_fault: str = ""
    avoidability: str = ""
    action: str = ""

    def __post_init__(self) -> None:
        allowed = {"horizon": ("near_term", "long_horizon"),
                   "expectation": ("expected", "unexpected"),
                   "at_fault": ("", "other", "ego"),
                   "avoidability": ("", "avoidable", "inevitable")}
        allowed["action"] = ("", *ACTIONS)
        for name, values in allowed.items():
            if getattr(self, name) not in values:
                raise ValueError(f"{name} must be one of {values}; got {getattr(self, name)!r}")
        if self.action and (self.at_fault or self.avoidability):
            raise ValueError("an expectation on a risk-map action takes no at_fault or "
                             "avoidability")

    def found_in(self, events: pd.DataFrame, risk_map: pd.DataFrame) -> bool:
        """Whether some risk event (or, with ``action``, some risk-map step) has this class."""
        if self.action:
            return bool(((risk_map[f"horizon_{self.action}"] == self.horizon)
                         & (risk_map[f"expectation_{self.action}"] == self.expectation)).any())
        hit = (events["horizon"] == self.horizon) & (events["expectation"] == self.expectation)
        if self.at_fault:
            hit &= events["at_fault"] == self.at_fault
        if self.avoidability:
            hit &= events["avoidability"] == self.avoidability
        return bool(hit.any())


@dataclass(frozen=True)
class NoiseLevel:
    """A named measurement-noise level (see :class:`NoiseModel`)."""

    name: str
    white_std: float = 0.05
    brownian_std: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        self.model()

    def model(self) -> NoiseModel:
        """The noise model."""
        return NoiseModel(self.white_std, self.brownian_std, self.dropout)


@dataclass(frozen=True)
class Scenario:
    """A traffic scenario file (``scenarios/*.toml``).

    Attributes:
        scenario: Scenario name; results go to ``results/<scenario>/``.
        env: highway-env environment id, e.g. ``highway-v0`` or ``merge-v0``.
        lane_change: Lane-change duration settings.
        noise: Measurement noise levels.
        description: Free text.
        env_config: highway-env configuration overrides (unknown keys are rejected).
        bank: Bank parameters.
        risk: Risk assessment settings (prediction horizon, thresholds, the ego's limits).
        actors: Scripted vehicles placed around the ego.
        expect: Risk classes the scenario must produce.
        seeds: Episodes per lane-change setting (seeds ``0 .. seeds - 1``).
        duration: Episode length [s].
        frequency: Simulation and observation frequency [Hz]; the sampling time is its inverse.
        sensor_range: Range of the ego's sensor [m].
        ego: How the ego drives while it records: ``idm`` (highway-env's IDM/MOBIL, like the
            traffic) or ``idle`` (highway-env's IDLE meta-action: it keeps its lane and speed).
        warmup: Seconds a vehicle is tracked before its lane changes and alarms count.
        grace: Seconds after a lane change's end before straight driving counts again.
        threshold: Detection threshold.
        tracks_seeds: How many seeds go into ``tracks.csv`` (it grows fast).
        calibration_seeds: Episodes used by ``behavior-id calibrate``.
    """

    scenario: str
    env: str
    lane_change: tuple[LaneChangeSetting, ...]
    noise: tuple[NoiseLevel, ...]
    description: str = ""
    env_config: dict[str, Any] = field(default_factory=dict)
    bank: ManeuverBankConfig = field(default_factory=ManeuverBankConfig)
    risk: RiskSettings = field(default_factory=RiskSettings)
    actors: tuple[Actor, ...] = ()
    expect: tuple[ExpectedRisk, ...] = ()
    seeds: int = 20
    duration: float = 40.0
    frequency: float = 10.0
    sensor_range: float = 200.0
    ego: str = "idm"
    warmup: float = 1.0
    grace: float = 2.0
    threshold: float = DEFAULT_THRESHOLD
    tracks_seeds: int = 1
    calibration_seeds: int = 10

    def __post_init__(self) -> None:
        for name in ("duration", "frequency", "sensor_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)!r}")
        for name in ("warmup", "grace"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0; got {getattr(self, name)!r}")
        for name in ("seeds", "calibration_seeds"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1; got {getattr(self, name)!r}")
        if self.ego not in EGO_DRIVERS:
            raise ValueError(f"ego must be one of {EGO_DRIVERS}; got {self.ego!r}")
        if self.tracks_seeds < 0:
            raise ValueError(f"tracks_seeds must be >= 0; got {self.tracks_seeds!r}")
        if self.tracks_seeds == 0 and any(e.action for e in self.expect):
            raise ValueError("an expect entry with an action reads risk_map.csv, which needs "
                             "tracks_seeds >= 1; got tracks_seeds = 0")
        if not 0 < self.threshold < 1:
            raise ValueError(f"threshold must be in (0, 1); got {self.threshold!r}")
        for key in ("simulation_frequency", "policy_frequency", "other_vehicles_type"):
            if key in self.env_config:
                raise ValueError(f"env_config.{key} is set by the scenario (frequency, "
                                 "lane_change); remove it")
        for group in ("lane_change", "noise"):
            names = [item.name for item in getattr(self, group)]
            if not names or len(set(names)) != len(names):
                raise ValueError(f"{group} must be non-empty with unique names; got {names!r}")

    @property
    def dt(self) -> float:
        """Sampling time [s]."""
        return 1.0 / self.frequency

    @property
    def steps(self) -> int:
        """Steps per episode."""
        return round(self.duration * self.frequency)

    def env_settings(self, setting: LaneChangeSetting) -> dict[str, Any]:
        """The testbed's highway-env settings for one lane-change setting (besides env_config)."""
        from behavior_id.adapters.vehicle_classes import lane_change_vehicle

        return {"simulation_frequency": self.frequency,
                "policy_frequency": self.frequency, "duration": self.duration,
                "other_vehicles_type": lane_change_vehicle(setting.tau_lateral,
                                                           setting.tau_heading)}


def load(path: str | Path, data: dict) -> Scenario:
    """Build the scenario from a parsed file, rejecting unknown keys."""
    return build_from_file(Scenario, path, data)


