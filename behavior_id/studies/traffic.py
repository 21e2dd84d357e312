"""Lane-change identification in highway-env traffic: one bank row per vehicle in sensor range.

For every lane-change setting and seed, one highway-env episode is simulated and recorded
(:mod:`behavior_id.adapters.traffic_recording`). Each noise level draws its measurements from
``numpy.random.default_rng([seed, noise index])``, and every bank variant runs on exactly those
measurements, so the same seed gives the same traffic at every noise level and the variants are
compared on identical data.

Bank variants: see :mod:`behavior_id.core.maneuver_bank`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from behavior_id.atomic_io import write_csv, write_text
from behavior_id.config_loading import ConfigError, build_from_file
from behavior_id.core.detection import DEFAULT_THRESHOLD
from behavior_id.core.lane_change_events import lane_change_events
from behavior_id.core.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.measurement_noise import MeasurementNoise, NoiseModel
from behavior_id.core.pair_risk import RiskSettings
from behavior_id.core.risk_map import ACTIONS
from behavior_id.core.tracked_bank import TrackedBank
from behavior_id.core.traffic_metrics import (
    LABELS,
    confusion,
    event_detections,
    false_alarms,
    model_of_direction,
)
from behavior_id.studies.traffic_risk import RiskRecorder, summarize_risk
from behavior_id.study_figures import plot_traffic
from behavior_id.summary_table import markdown, risk_markdown

MAIN_VARIANT = "lane_target"
#: Columns of a lane-change event's detection row (before the run's tags).
DETECTION_COLUMNS = ["vehicle_id", "maneuver", "onset_s", "crossing_s", "end_s", "tracked_s",
                     "detected_s", "latency_s", "before_crossing", "lead_s", "predicted"]
#: Seeds of the calibration episodes start here, apart from the evaluation seeds.
CALIBRATION_SEED0 = 100_000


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


# -- simulation ---------------------------------------------------------------------------------


def record(scenario: Scenario, setting: LaneChangeSetting, seeds: list[int],
           progress: bool) -> list[tuple[int, pd.DataFrame, float, pd.DataFrame]]:
    """Simulate and record one episode per seed: ``(seed, rows, lane_width, ego)``."""
    from behavior_id.adapters.traffic_recording import make_env, record_episode

    try:
        env = make_env(scenario.env, scenario.env_config, scenario.env_settings(setting))
    except ValueError as error:
        raise ConfigError(f"scenario {scenario.scenario!r}: {error}") from error
    lane_width = float(env.unwrapped.road.network.lanes_list()[0].width)
    out = []
    for seed in tqdm(seeds, desc=f"{scenario.scenario}/{setting.name} simulate", unit="episode",
                     disable=not progress):
        seen, own = record_episode(env, seed, scenario.steps, scenario.sensor_range,
                                   scenario.actors, ego_drives=scenario.ego == "idm")
        rows = pd.DataFrame(seen).sort_values(["vehicle", "step"], kind="stable")
        out.append((seed, rows, lane_width, pd.DataFrame(own)))
    env.close()
    return out


def events_of(rows: pd.DataFrame, lane_width: float, warmup_steps: int) -> pd.DataFrame:
    """Lane-change events of one recorded episode (see :mod:`.lane_change_events`)."""
    found = lane_change_events(*(rows[c].to_numpy() for c in
                                 ("vehicle", "step", "lane", "target", "side", "target_offset")),
                               lane_width, warmup=warmup_steps)
    return pd.DataFrame(found)


def calibrate(scenario: Scenario, progress: bool = True) -> pd.DataFrame:
    """Measure the lane-change length and duration of every setting at the scenario's speeds.

    Completed (not aborted) lane changes of ``calibration_seeds`` episodes are measured from
    onset to end: the median longitudinal distance is the sinusoidal banks' L, and a least-squares
    fit of the lateral acceleration gives the lane-target banks' gains
    (:func:`~behavior_id.core.lane_target.fit_gains`).
    """
    from behavior_id.core.lane_target import fit_gains

    seeds = [CALIBRATION_SEED0 + i for i in range(scenario.calibration_seeds)]
    table = []
    for setting in scenario.lane_change:
        lengths, durations, speeds, offsets, ys = [], [], [], [], []
        for _, rows, lane_width, _ in record(scenario, setting, seeds, progress):
            events = events_of(rows, lane_width, round(scenario.warmup * scenario.frequency))
            events = events[~events["aborted"] & (events["crossing"] >= 0)]
            by_key = rows.set_index(["vehicle", "step"])
            for event in events.itertuples():
                x0 = by_key.loc[(event.vehicle, event.onset), "x"]
                x1 = by_key.loc[(event.vehicle, event.end), "x"]
                lengths.append(x1 - x0)
                durations.append((event.end - event.onset) * scenario.dt)
                speeds.append(by_key.loc[(event.vehicle, event.onset), "speed"])
                span = by_key.loc[event.vehicle].loc[event.onset:event.end]
                offsets.append(span["target_offset"].to_numpy())
                ys.append(span["y"].to_numpy())
        if not lengths:
            raise ConfigError(f"scenario {scenario.scenario!r}, lane_change {setting.name!r}: "
                              "no completed lane change to calibrate on")
        stiffness, damping, residual = fit_gains(offsets, ys, scenario.dt)
        table.append({"setting": setting.name, "events": len(lengths),
                      "length_m": float(np.median(lengths)),
                      "duration_s": float(np.median(durations)),
                      "speed_mps": float(np.median(speeds)),
                      "stiffness_per_s2": stiffness, "damping_per_s": damping,
                      "accel_residual_mps2": residual})
    return pd.DataFrame(table)


# -- identification -----------------------------------------------------------------------------


def identify(scenario: Scenario, rows: pd.DataFrame, seed: int, noise_index: int,
             lane_width: float, shape: LaneChangeShape,
             observer: Callable[[int, TrackedBank], None] | None = None
             ) -> dict[str, pd.DataFrame]:
    """Run every bank variant on one episode at one noise level.

    Args:
        scenario: The scenario.
        rows: The recorded episode.
        seed: Its seed.
        noise_index: Index of the noise level.
        lane_width: Lane width [m].
        shape: Calibrated lane-change shape.
        observer: Called as ``observer(step, tracked)`` after every step of the main variant.

    Returns:
        Per variant, a long table of the bank's weights and estimates per step and vehicle.
    """
    noise_level = scenario.noise[noise_index]
    noise = MeasurementNoise(noise_level.model(), np.random.default_rng([seed, noise_index]))
    by_step = rows.sort_values(["step", "vehicle"], kind="stable")
    steps = by_step["step"].to_numpy()
    all_ids, all_xy = by_step["vehicle"].to_numpy(), by_step[["x", "y"]].to_numpy()
    all_direction = by_step["direction"].to_numpy()
    cuts = np.flatnonzero(np.diff(steps)) + 1
    measured = []
    for part in np.split(np.arange(len(steps)), cuts):
        ids = all_ids[part]
        measured.append((int(steps[part[0]]) if part.size else 0, ids,
                         noise.measure(ids, all_xy[part], scenario.dt), all_direction[part]))
    out = {}
    for variant in scenario.bank.variants:
        tracked = scenario.bank.build(variant, scenario.dt, lane_width, shape,
                                      noise_level.white_std)
        chunks = []
        for step, ids, z, sign in measured:
            tracked.update(ids, z, sign)
            if observer is not None and variant == MAIN_VARIANT:
                observer(step, tracked)
            bank = tracked.bank
            chunks.append(np.column_stack([np.full(bank.n_tracks, step), tracked.ids,
                                           bank.weights, bank.x]))
        table = np.concatenate(chunks) if chunks else np.empty((0, 9))
        frame = pd.DataFrame(table, columns=["step", "vehicle", "p_straight", "p_left",
                                             "p_right", "x_est", "vx_est", "y_est", "vy_est"])
        frame[["step", "vehicle"]] = frame[["step", "vehicle"]].astype(np.int64)
        out[variant] = frame.sort_values(["vehicle", "step"], kind="stable")
    return out


def evaluate(scenario: Scenario, events: pd.DataFrame, estimates: pd.DataFrame,
             truth: pd.DataFrame, lane_width: float
             ) -> tuple[pd.DataFrame, dict[str, float], np.ndarray, pd.Series]:
    """Score one variant on one episode.

    Straight driving, where false alarms are counted, is every estimate row whose vehicle
    targets no other lane and is within 0.1 lane widths of its lane's centre (from the
    simulator), outside any lane-change event and its grace period, after the track's warm-up.

    Returns:
        Per-event detections, false-alarm and error counts ``{"alarms", "straight_min",
        "position_sq_err", "position_n"}`` (the squared position error [m^2] summed over the
        estimate rows after each track's warm-up, and their number), the step-level
        confusion counts, and the true model index per estimate row.
    """
    dt, warmup = scenario.dt, round(scenario.warmup * scenario.frequency)
    grace = round(scenario.grace * scenario.frequency)
    weights_all = estimates[["p_straight", "p_left", "p_right"]].to_numpy()
    vehicles = estimates["vehicle"].to_numpy()
    steps = estimates["step"].to_numpy()
    true_model = np.zeros(len(estimates), dtype=np.int64)
    at = truth.set_index(["vehicle", "step"]).reindex(
        pd.MultiIndex.from_arrays([vehicles, steps]))
    straight = ((at["side"].to_numpy() == 0)
                & (np.abs(at["target_offset"].to_numpy()) <= 0.1 * lane_width))
    rows = []
    starts = {v: i for i, v in reversed(list(enumerate(vehicles)))}
    ends = {v: i + 1 for i, v in enumerate(vehicles)}
    for event in events.itertuples():
        if event.vehicle not in starts:
            continue
        lo, hi = starts[event.vehicle], ends[event.vehicle]
        first = steps[lo]
        in_window = (steps[lo:hi] >= event.onset) & (steps[lo:hi] <= event.end + grace)
        straight[lo:hi] &= ~in_window
        if event.aborted:
            continue
        true_model[lo:hi][(steps[lo:hi] >= event.onset) & (steps[lo:hi] <= event.end)] = \
            model_of_direction(event.direction)
        tracked_for = event.onset - first
        latency, predicted = event_detections(weights_all[lo:hi], event.onset, event.end,
                                              first, dt, scenario.threshold)
        truth = int(model_of_direction(event.direction))
        detected = latency[truth]
        crossing = event.crossing * dt if event.crossing >= 0 else np.nan
        rows.append({
            "vehicle_id": int(event.vehicle), "maneuver": LABELS[truth],
            "onset_s": event.onset * dt, "crossing_s": crossing, "end_s": event.end * dt,
            "tracked_s": tracked_for * dt, "detected_s": event.onset * dt + detected,
            "latency_s": detected,
            "before_crossing": bool(np.isfinite(detected) and event.onset * dt + detected
                                    <= crossing + 1e-9),
            "lead_s": crossing - (event.onset * dt + detected),
            "predicted": LABELS[predicted] if predicted >= 0 else "none",
        })
    # alarms count after each track's warm-up
    age = steps - steps[[starts[v] for v in vehicles]]
    straight &= age >= warmup
    alarms = 0
    for v in starts:
        lo, hi = starts[v], ends[v]
        alarms += false_alarms(weights_all[lo:hi], straight[lo:hi], scenario.threshold)
    counts = confusion(true_model[age >= warmup], weights_all[age >= warmup])
    # |p_est - p|^2 = (x_est - x)^2 + (y_est - y)^2 over the rows after the warm-up
    error = (estimates[["x_est", "y_est"]].to_numpy() - at[["x", "y"]].to_numpy())[age >= warmup]
    return (pd.DataFrame(rows, columns=DETECTION_COLUMNS),
            {"alarms": alarms, "straight_min": straight.sum() * dt / 60,
             "position_sq_err": float(np.sum(error ** 2)), "position_n": len(error)}, counts,
            pd.Series(true_model, index=estimates.index))


def _quantile(values: pd.Series, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else np.nan


def summarize(events: pd.DataFrame, alarms: pd.DataFrame) -> pd.DataFrame:
    """One row per lane-change setting, noise level, variant and maneuver (and ``all``)."""
    keys = ["setting", "noise", "variant"]
    table = []
    for key, group in alarms.groupby(keys, sort=False):
        ev = events.merge(pd.DataFrame([dict(zip(keys, key, strict=True))]), on=keys)
        fa_rate = group["alarms"].sum() / max(group["straight_min"].sum(), 1e-12)
        for maneuver in ("left", "right", "all"):
            sel = ev if maneuver == "all" else ev[ev["maneuver"] == maneuver]
            lat = sel["latency_s"].dropna()
            table.append({
                **dict(zip(keys, key, strict=True)), "maneuver": maneuver, "events": len(sel),
                "identified_pct": 100 * sel["latency_s"].notna().mean() if len(sel) else np.nan,
                "before_crossing_pct": 100 * sel["before_crossing"].mean() if len(sel)
                else np.nan,
                "median_latency_s": _quantile(lat, 50), "p10_latency_s": _quantile(lat, 10),
                "p90_latency_s": _quantile(lat, 90),
                "within_0.5s_pct": 100 * (sel["latency_s"] <= 0.5).mean() if len(sel)
                else np.nan,
                "within_1s_pct": 100 * (sel["latency_s"] <= 1.0).mean() if len(sel) else np.nan,
                "misclassified_pct": 100 * ((sel["predicted"] != sel["maneuver"])
                                            & (sel["predicted"] != "none")).mean()
                if len(sel) else np.nan,
                "median_lead_s": _quantile(sel["lead_s"].dropna(), 50),
                "false_alarms_per_vehicle_min": fa_rate,
                "straight_vehicle_min": group["straight_min"].sum(),
                "position_rmse_m": float(np.sqrt(group["position_sq_err"].sum()
                                                 / max(group["position_n"].sum(), 1))),
            })
    return pd.DataFrame(table)


def calibration_path(out_dir: Path) -> Path:
    """Where the calibration table of a scenario lives."""
    return out_dir / "calibration.csv"


CALIBRATED = ("length_m", "stiffness_per_s2", "damping_per_s")


def shapes(scenario: Scenario, out_dir: Path, progress: bool) -> dict[str, LaneChangeShape]:
    """Lane-change shape per setting.

    From the calibration table (made if missing or stale), with the scenario's own bank values
    where set.
    """
    bank = scenario.bank
    if None not in (bank.length, bank.stiffness, bank.damping):
        return {s.name: bank.shape(LaneChangeShape()) for s in scenario.lane_change}
    path = calibration_path(out_dir)
    table = pd.read_csv(path) if path.is_file() else None
    if (table is None or set(table["setting"]) != {s.name for s in scenario.lane_change}
            or not set(CALIBRATED) <= set(table.columns)):
        write_csv(calibrate(scenario, progress), path)
        table = pd.read_csv(path)  # the written (rounded) values, as every later run reads them
    return {row.setting: bank.shape(LaneChangeShape(*(getattr(row, c) for c in CALIBRATED)))
            for row in table.itertuples()}


def run(scenario: Scenario, out_dir: str | Path, *, seeds: int | None = None,
        progress: bool = True) -> pd.DataFrame:
    """Run the scenario and write its tables and figures into ``out_dir``.

    Tables: ``events.csv``, ``summary.csv`` (and as Markdown, ``summary.md``), ``tracks.csv``,
    ``confusion.csv``, ``risk_events.csv``, ``risk_summary.csv`` (and ``risk_summary.md``),
    ``risk_map.csv`` (the ego's candidates per step, first seed and noise level) and, for a
    scenario that states expected risk classes, ``expectations.csv`` (each with whether the
    run produced it); figures: ``lane_change_weights.png`` and ``variants.png``.

    Args:
        scenario: The scenario.
        out_dir: Output folder.
        seeds: Override of the number of seeds.
        progress: Show progress bars.

    Returns:
        The summary table.
    """
    out = Path(out_dir)
    n_seeds = scenario.seeds if seeds is None else seeds
    shape = shapes(scenario, out, progress)
    event_tables, alarm_rows, confusion_rows, track_tables = [], [], [], []
    risk_tables, map_tables = [], []
    for setting in scenario.lane_change:
        recordings = record(scenario, setting, list(range(n_seeds)), progress)
        cells = [(rec, k) for rec in recordings for k in range(len(scenario.noise))]
        for (seed, rows, lane_width, ego), k in tqdm(cells, desc=f"{scenario.scenario}/"
                                                 f"{setting.name} identify", unit="cell",
                                                 disable=not progress):
            events = events_of(rows, lane_width, round(scenario.warmup * scenario.frequency))
            lanes = np.union1d(rows["lane"].unique(), ego["lane"].unique())
            risk = RiskRecorder(ego, rows, lane_width, -lane_width * lanes,
                                shape[setting.name], scenario.risk, scenario.dt)
            estimates = identify(scenario, rows, seed, k, lane_width, shape[setting.name],
                                 observer=risk)
            label = {"scenario": scenario.scenario, "setting": setting.name,
                     "noise": scenario.noise[k].name}
            risk_tables.append(risk.events().assign(**label, seed=seed))
            if seed < scenario.tracks_seeds and k == 0:
                map_tables.append(pd.DataFrame(risk.risk_map).assign(**label, seed=seed))
            for variant, est in estimates.items():
                scored, fa, counts, truth = evaluate(scenario, events, est, rows, lane_width)
                tags = {**label, "variant": variant, "seed": seed}
                event_tables.append(scored.assign(**tags))
                alarm_rows.append({**tags, **fa})
                for i, name in enumerate(LABELS):
                    confusion_rows.append({**tags, "true": name,
                                           **{f"pred_{p}": int(counts[i, j])
                                              for j, p in enumerate(LABELS)}})
                if variant == MAIN_VARIANT and seed < scenario.tracks_seeds:
                    track_tables.append(_track_rows(est, truth, scenario.dt, tags))
    events = pd.concat(event_tables, ignore_index=True) if event_tables else pd.DataFrame()
    front = ["scenario", "setting", "noise", "variant", "seed"]
    events = events[front + [c for c in events.columns if c not in front]]
    alarms = pd.DataFrame(alarm_rows)
    summary = summarize(events, alarms)
    summary.insert(0, "scenario", scenario.scenario)
    conf = (pd.DataFrame(confusion_rows).groupby(["scenario", "setting", "noise", "variant",
                                                  "true"], sort=False).sum(numeric_only=True)
            .drop(columns="seed").reset_index())
    write_csv(events, out / "events.csv")
    write_csv(summary, out / "summary.csv")
    write_text(markdown(summary), out / "summary.md")
    write_csv(conf, out / "confusion.csv")
    risk_events = pd.concat(risk_tables, ignore_index=True)
    front = ["scenario", "setting", "noise", "seed"]
    risk_events = risk_events[front + [c for c in risk_events.columns if c not in front]]
    write_csv(risk_events, out / "risk_events.csv")
    risk_summary = summarize_risk(risk_events, front[:3])
    write_csv(risk_summary, out / "risk_summary.csv")
    write_text(risk_markdown(risk_summary), out / "risk_summary.md")
    maps = pd.DataFrame()
    if map_tables:
        maps = pd.concat(map_tables, ignore_index=True)
        maps.insert(len(front), "t_s", maps.pop("step") * scenario.dt)
        maps = maps[front + [c for c in maps.columns if c not in front]]
        write_csv(maps, out / "risk_map.csv")
    if scenario.expect:
        found = [{**dataclasses.asdict(e), "found": e.found_in(risk_events, maps)}
                 for e in scenario.expect]
        write_csv(pd.DataFrame(found), out / "expectations.csv")
    if track_tables:
        write_csv(pd.concat(track_tables, ignore_index=True), out / "tracks.csv")
    plot_traffic(out, f"{scenario.scenario}: {n_seeds} episodes per setting, "
                      f"threshold {scenario.threshold}", MAIN_VARIANT)
    return summary


def _track_rows(est: pd.DataFrame, truth: pd.Series, dt: float, tags: dict) -> pd.DataFrame:
    rows = est.assign(t_s=est["step"] * dt, true_state=[LABELS[i] for i in truth])
    rows = rows.rename(columns={"vehicle": "vehicle_id"}).drop(columns="step")
    front = {k: tags[k] for k in ("scenario", "setting", "noise", "seed")}
    return rows.assign(**front)[[*front, "t_s", "vehicle_id", "x_est", "vx_est", "y_est",
                                 "vy_est", "p_straight", "p_left", "p_right", "true_state"]]
