"""The traffic scenario file (``scenarios/*.toml``): its schema, validated on load.

Unknown keys, in the testbed's tables and in ``[env_config]`` alike, are errors (the
strict loading of :mod:`behavior_id.config.loading`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from behavior_id.config.loading import build_from_file
from behavior_id.core.risk.pair_risk import RiskSettings
from behavior_id.core.risk.risk_map import ACTIONS
from behavior_id.core.roads.reference_path import ReferencePath
from behavior_id.core.scoring.detection import DEFAULT_THRESHOLD
from behavior_id.core.tracking.maneuver_bank import ManeuverBankConfig
from behavior_id.core.tracking.measurement_noise import NoiseModel
from behavior_id.core.truth.position_truth import PositionTruthRule

SIMULATORS = ("highway-env", "sumo")
SUMO_MODELS = ("SL2015", "LC2013")


#: The SUMO keys of a lane-change setting per model, and their defaults.
SUMO_MODEL_KEYS = {"SL2015": {"lateral_resolution": 0.8, "max_speed_lat": 1.0, "lc_sigma": 0.0},
                   "LC2013": {"duration": 5.0}}
#: vType attributes the testbed writes itself (from the lane-change setting).
SUMO_VTYPE_OWN = ("id", "laneChangeModel", "maxSpeedLat", "lcSigma")


@dataclass(frozen=True)
class LaneChangeSetting:
    """A lane-change setting of the other vehicles.

    highway-env takes the lateral time constants of its controller; SUMO takes its
    lane-change model: the sublane model ``SL2015`` (continuous lateral motion at up to
    ``max_speed_lat``, lateral imperfection ``lc_sigma``, on sublanes of
    ``lateral_resolution``) or ``LC2013`` with SUMO's continuous lane change (a lateral ramp
    at constant lateral speed over ``duration``: ``lane width / duration``).

    Each SUMO key belongs to one model (:data:`SUMO_MODEL_KEYS`); absent, it takes that model's
    default, and it stays ``None`` for the other model and for highway-env, which reject it.

    Attributes:
        name: Name used in the tables (e.g. ``fast``, ``realistic``, ``sl2015``).
        tau_lateral: highway-env: lateral position time constant [s] (its default is 0.6).
        tau_heading: highway-env: heading time constant [s] (its default is 0.2).
        model: SUMO: ``SL2015`` or ``LC2013``.
        lateral_resolution: SUMO, SL2015: sublane width [m] (``--lateral-resolution``),
            at most the lane width; default 0.8.
        max_speed_lat: SUMO, SL2015: the vehicles' largest lateral speed [m/s]
            (``maxSpeedLat``); default 1.0.
        lc_sigma: SUMO, SL2015: lateral positioning imperfection [m] (``lcSigma``); default 0.
        duration: SUMO, LC2013: the lane change's duration [s] (``--lanechange.duration``),
            at least one step; default 5.0.
    """

    name: str
    tau_lateral: float | None = None
    tau_heading: float | None = None
    model: str | None = None
    lateral_resolution: float | None = None
    max_speed_lat: float | None = None
    lc_sigma: float | None = None
    duration: float | None = None

    def __post_init__(self) -> None:
        for name in ("tau_lateral", "tau_heading"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"{name} must be > 0; got {value!r}")
        if self.model is not None and self.model not in SUMO_MODELS:
            raise ValueError(f"model must be one of {SUMO_MODELS}; got {self.model!r}")
        own = SUMO_MODEL_KEYS.get(self.model, {})
        for keys in SUMO_MODEL_KEYS.values():
            for key in keys:
                value = getattr(self, key)
                if key not in own:
                    if value is not None:
                        owner = "SL2015" if key in SUMO_MODEL_KEYS["SL2015"] else "LC2013"
                        raise ValueError(f"lane_change {self.name!r}: {key} is a setting of "
                                         f"model = \"{owner}\"; got model = {self.model!r}")
                elif value is None:
                    object.__setattr__(self, key, own[key])
        for name in ("lateral_resolution", "max_speed_lat", "duration"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"{name} must be > 0; got {value!r}")
        if self.lc_sigma is not None and not self.lc_sigma >= 0:
            raise ValueError(f"lc_sigma must be >= 0; got {self.lc_sigma!r}")

    def check_for(self, simulator: str) -> None:
        """Check that the setting has what ``simulator`` needs, and nothing of the other's.

        Raises:
            ValueError: Naming the setting and the missing or foreign key.
        """
        highway = (self.tau_lateral, self.tau_heading)
        if simulator == "highway-env" and (None in highway or self.model is not None):
            raise ValueError(f"lane_change {self.name!r}: highway-env takes tau_lateral and "
                             f"tau_heading (and no model)")
        if simulator == "sumo" and (self.model is None or highway != (None, None)):
            raise ValueError(f"lane_change {self.name!r}: sumo takes a model (SL2015 or "
                             f"LC2013), not tau_lateral or tau_heading")


#: Distance [m] before the road's end where the observed stretch ends by default.
SUMO_END_MARGIN = 100.0


@dataclass(frozen=True)
class SumoRoad:
    """A SUMO road and its traffic, built at run time (:mod:`behavior_id.adapters.sumo.network`).

    The road is one-way, its lanes parallel: ``points`` is the centre line of lane 0, SUMO's
    rightmost lane, and lane ``k`` lies ``k lane_width`` to its left (ISO 8855). That line is
    the road frame's reference: on a straight road from the origin along +x the road frame is
    the world frame. A bend is a polyline (a finely sampled arc for a smooth one).

    Attributes:
        points: The centre line of lane 0 ``[[x, y], ...]`` [m] in driving order (a straight
            road has two points; more make it bend, by less than 120 degrees at a vertex).
        lanes: Number of lanes, all in the direction of travel.
        lane_width: Lane width [m].
        speed_limit: Speed limit [m/s]; each vehicle drives at its own multiple of it (SUMO's
            ``speedFactor``, by default normal with mean 1 and deviation 0.1).
        flow: Vehicles entering per hour, over all lanes [veh/h].
        warmup: Simulated time before the recording starts [s], so the road fills (about its
            length over the speed limit).
        observe_from: Start of the observed stretch along the road [m].
        observe_to: End of the observed stretch [m] (0: :data:`SUMO_END_MARGIN` before the
            road's end).
        vtype: Further SUMO vType attributes of the traffic (e.g. ``speedFactor``,
            ``lcSpeedGain``), as SUMO spells them; SUMO checks them against its schema when
            it loads them. The lane-change setting writes :data:`SUMO_VTYPE_OWN` itself.
    """

    points: tuple[tuple[float, ...], ...] = ((0.0, 0.0), (3000.0, 0.0))
    lanes: int = 4
    lane_width: float = 3.5
    speed_limit: float = 33.33
    flow: float = 3000.0
    warmup: float = 120.0
    observe_from: float = 100.0
    observe_to: float = 0.0
    vtype: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.points) < 2 or any(len(p) != 2 for p in self.points):
            raise ValueError(f"points must hold at least two [x, y] pairs; got {self.points!r}")
        ReferencePath(np.asarray(self.points, dtype=np.float64))  # validates the polyline
        if self.lanes < 1:
            raise ValueError(f"lanes must be >= 1; got {self.lanes!r}")
        for name in ("lane_width", "speed_limit", "flow"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)!r}")
        for name in ("warmup", "observe_from", "observe_to"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0; got {getattr(self, name)!r}")
        start, end = self.observed
        if not start < end <= self.length:
            raise ValueError(f"the observed stretch {start!r} .. {end!r} m must be non-empty "
                             f"and on the road (length {self.length:.6g} m; observe_to = 0 "
                             f"ends it {SUMO_END_MARGIN:g} m before the end)")
        for key, value in self.vtype.items():
            if key in SUMO_VTYPE_OWN:
                raise ValueError(f"vtype.{key} is written by the testbed from the lane-change "
                                 f"setting; remove it")
            if not isinstance(value, str | int | float):
                raise ValueError(f"vtype.{key} = {value!r}: expected a string, number or "
                                 f"boolean")

    @property
    def length(self) -> float:
        """Length of the road along lane 0 [m]."""
        return float(np.sum(np.hypot(*np.diff(np.asarray(self.points, dtype=np.float64),
                                                axis=0).T)))

    @property
    def observed(self) -> tuple[float, float]:
        """The observed stretch ``(start, end)`` along the road [m]."""
        end = self.observe_to if self.observe_to > 0 else self.length - SUMO_END_MARGIN
        return float(self.observe_from), float(end)


EGO_DRIVERS = ("idm", "idle")
ACTOR_KINDS = ("cut_in", "stopped", "parked", "oncoming")


@dataclass(frozen=True)
class Actor:
    """A scripted vehicle (:mod:`behavior_id.adapters.highway.scripted_actors`).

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
    """A named measurement-noise level (see :class:`NoiseModel`).

    Attributes:
        name: The level's name in the result tables, e.g. ``white_5cm``.
        white_std: Standard deviation of white position noise per axis [m].
        brownian_std: Standard deviation per square root of a second of a per-vehicle random
            walk added to the positions [m/sqrt(s)].
        dropout: Probability that a measurement is missing (reported as NaN).
    """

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
        lane_change: Lane-change settings.
        noise: Measurement noise levels.
        simulator: ``highway-env`` or ``sumo``.
        env: highway-env environment id, e.g. ``highway-v0`` or ``merge-v0``.
        sumo: The SUMO road and traffic (``simulator = "sumo"``).
        description: Free text.
        env_config: highway-env configuration overrides (unknown keys are rejected).
        bank: Bank parameters.
        truth: The rule that reads lane changes from positions (:mod:`.position_truth`),
            which the runs score beside the simulator's intent and the calibration cuts the
            traffic with; its ``warmup`` and ``grace`` are the scenario's own
            (:attr:`position_rule`).
        risk: Risk assessment settings (prediction horizon, thresholds, the ego's limits).
        actors: Scripted vehicles placed around the ego.
        expect: Risk classes the scenario must produce.
        seeds: Episodes per lane-change setting (seeds ``0 .. seeds - 1``).
        duration: Episode length [s].
        frequency: Simulation and observation frequency [Hz]; the sampling time is its inverse.
        sensor_range: Range of the ego's sensor [m].
        ego: How the ego drives while it records: ``idm`` (highway-env's IDM/MOBIL, like the
            traffic) or ``idle`` (highway-env's IDLE meta-action: it keeps its lane and speed).
            A SUMO scenario has no ego: its sensor sees the whole observed stretch.
        warmup: Seconds a vehicle is tracked before its lane changes and alarms count.
        grace: Seconds after a lane change's end before straight driving counts again.
        threshold: Detection threshold.
        tracks_seeds: How many seeds go into ``tracks.csv`` (it grows fast).
        calibration_seeds: Episodes used by ``behavior-id calibrate``.
    """

    scenario: str
    lane_change: tuple[LaneChangeSetting, ...]
    noise: tuple[NoiseLevel, ...]
    simulator: str = "highway-env"
    env: str = ""
    sumo: SumoRoad | None = None
    description: str = ""
    env_config: dict[str, Any] = field(default_factory=dict)
    bank: ManeuverBankConfig = field(default_factory=ManeuverBankConfig)
    truth: PositionTruthRule = field(default_factory=PositionTruthRule)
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
        if self.simulator not in SIMULATORS:
            raise ValueError(f"simulator must be one of {SIMULATORS}; got {self.simulator!r}")
        if self.simulator == "highway-env" and (not self.env or self.sumo is not None):
            raise ValueError("a highway-env scenario needs env (e.g. env = \"highway-v0\") "
                             "and takes no [sumo] table")
        if self.simulator == "sumo" and (self.sumo is None or self.env or self.env_config
                                         or self.actors or self.expect or self.ego != "idm"):
            raise ValueError("a sumo scenario needs a [sumo] table and takes no env, "
                             "env_config, actors, expect or ego (it has no ego)")
        for setting in self.lane_change:
            setting.check_for(self.simulator)
            if self.simulator != "sumo" or not self.frequency > 0:
                continue
            if setting.model == "SL2015" and setting.lateral_resolution > self.sumo.lane_width:
                raise ValueError(f"lane_change {setting.name!r}: lateral_resolution = "
                                 f"{setting.lateral_resolution!r} must be at most the lane "
                                 f"width ({self.sumo.lane_width!r} m)")
            if setting.model == "LC2013" and setting.duration < 1.0 / self.frequency:
                raise ValueError(f"lane_change {setting.name!r}: duration = "
                                 f"{setting.duration!r} must be at least one step "
                                 f"({1.0 / self.frequency:g} s)")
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
    def position_rule(self) -> PositionTruthRule:
        """The truth-from-positions rule, with the scenario's warm-up and grace."""
        return dataclasses.replace(self.truth, warmup=self.warmup, grace=self.grace)

    @property
    def steps(self) -> int:
        """Steps per episode."""
        return round(self.duration * self.frequency)


def load(path: str | Path, data: dict) -> Scenario:
    """Build the scenario from a parsed file, rejecting unknown keys."""
    return build_from_file(Scenario, path, data)


