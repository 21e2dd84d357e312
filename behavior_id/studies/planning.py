"""The value of behavior identification to a planner, measured (``behavior-id plan``).

Seven policies drive the ego of a scenario's traffic, on the same seeds:

* ``mmae``: the risk-aware planner (:mod:`behavior_id.core.risk.risk_aware_planner`) on the risk map
  of the MMAE behavior predictions;
* ``constant_velocity``: the same planner on constant-velocity predictions of the bank's
  combined estimates (behavior-conditioned prediction switched off,
  :attr:`~behavior_id.core.risk.pair_risk.RiskSettings.prediction`);
* ``constant_velocity_filter``: the same planner on a stand-alone constant-velocity Kalman
  filter per track (:func:`~behavior_id.core.tracking.bank_recipes.constant_velocity_filter`):
  no maneuver model anywhere, the stricter baseline;
* ``mmae_before_fixes``: the MMAE planner as it was before its crash traces
  (:data:`BEFORE_FIXES`): highway-env's target speeds 20, 25, 30 m/s, the ego's candidates at
  constant rates from its nearest lane, no commitment to a lane change, conflict-free actions
  ranked by probability;
* ``idm_mobil``: highway-env's own IDM/MOBIL driver in the ego's place
  (:class:`~behavior_id.adapters.highway.vehicle_classes.IDMEgo`), desiring the planner's top
  target speed;
* ``idle``: highway-env's IDLE meta-action at every step;
* ``random``: a uniformly random meta-action at every step (``action_space`` seeded from the
  episode's seed).

Each episode runs in a :class:`~behavior_id.adapters.highway.planner_env.BehaviorEnv` built from the
scenario (its environment, configuration, frequency, duration, one lane-change setting and one
noise level) and records whether the ego crashed, its mean speed and its lane changes; a crash
of a planner on a risk map is traced (:mod:`behavior_id.studies.crash_trace`).
Episodes run in parallel on a local process pool (:mod:`behavior_id.runtime.cell_pool`); the
tables do not depend on the number of workers. Each finished episode is kept in
``<out>/.plan_cells/``, keyed by a hash of everything that determines it (the scenario, the
cell and the package's source code), so a run that is killed and restarted skips its finished
episodes, and a code change starts afresh.

The summary gives, per policy, the crash rate with its Wilson 95 % interval, the mean speed
and lane changes per episode with Student-t 95 % intervals, and, paired on the seeds, the MMAE
planner's crash rate minus the policy's with Newcombe's 95 % interval and McNemar's exact
one-sided p-value of the MMAE planner crashing less
(:mod:`behavior_id.core.scoring.paired_outcomes`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from behavior_id.config.loading import ConfigError
from behavior_id.core.scoring.paired_outcomes import paired_difference, wilson
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape
from behavior_id.reporting.policy_figures import plot_crashes, plot_plan
from behavior_id.runtime.atomic_io import write_csv, write_text
from behavior_id.runtime.cell_pool import cell_key, run_cells
from behavior_id.studies.crash_trace import CAUSES, TRACE_COLUMNS
from behavior_id.studies.traffic import Scenario, shapes

POLICIES = ("mmae", "mmae_before_fixes", "constant_velocity", "constant_velocity_filter",
            "idm_mobil", "idle", "random")
#: The policies that plan on the risk map, and the predictions they take.
PLANNERS = {"mmae": "behaviors", "mmae_before_fixes": "behaviors",
            "constant_velocity": "constant_velocity",
            "constant_velocity_filter": "constant_velocity_filter"}
#: The planner before the fixes its crash traces led to: a policy of its own, to measure them.
BEFORE_FIXES = "mmae_before_fixes"
EPISODE_COLUMNS = ["policy", "seed", "crashed", "mean_speed_mps", "lane_changes", "duration_s"]
#: Target speeds [m/s] of the planner's FASTER and SLOWER meta-actions. highway-env's own
#: (20, 25, 30) cannot slow the ego below 20 m/s, behind traffic that does; a scenario's
#: ``env_config.action`` replaces them.
TARGET_SPEEDS = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
#: Distance [m] from its target lane's centre beyond which the ego's lane change is under way.
UNDER_WAY = 0.5
#: The summary's columns of the paired comparison with ``mmae``.
PAIRED_COLUMNS = ["paired_seeds", "only_mmae_crashed", "only_policy_crashed",
                  "mmae_minus_policy", "mmae_minus_policy_low", "mmae_minus_policy_high",
                  "p_mmae_crashes_less"]


@dataclasses.dataclass(frozen=True)
class PlanCell:
    """One episode to run: everything a worker process needs."""

    scenario: Scenario
    setting: int
    noise: int
    shape: LaneChangeShape
    policy: str
    seed: int


def planner_config(scenario: Scenario) -> dict[str, object]:
    """The scenario's highway-env configuration with the planner's meta-actions.

    highway-env's ``DiscreteMetaAction`` with :data:`TARGET_SPEEDS`, unless the scenario's
    ``env_config`` sets its own ``action``.
    """
    config = dict(scenario.env_config)
    config.setdefault("action", {"type": "DiscreteMetaAction",
                                 "target_speeds": list(TARGET_SPEEDS)})
    return config


def planner_action(obs: dict[str, object], highway: object, fixed: bool = True) -> int:
    """The risk-aware planner's action on a :class:`BehaviorEnv` observation.

    The ego's lane change under way, for the planner's commitment, is read from highway-env:
    towards its target lane's centre while more than :data:`UNDER_WAY` [m] from it
    (:func:`~behavior_id.adapters.highway.lanes.lane_truth`'s offset), also after highway-env
    has moved its lane index to the target. ``fixed=False`` is the planner before its crash
    traces: no commitment, conflict-free actions ranked by probability.
    """
    from behavior_id.adapters.highway.lanes import lane_truth
    from behavior_id.core.risk.risk_aware_planner import choose_action

    risk_map = obs["risk_map"]
    offset = lane_truth(highway.road.network, highway.vehicle)[3]  # from the target, left +
    changing = 1 if offset < -UNDER_WAY else (-1 if offset > UNDER_WAY else 0)
    return choose_action(risk_map["p_collision"], risk_map["horizon"], obs["action_mask"],
                         changing=changing if fixed else 0, free_by_progress=fixed)


def run_episode(cell: PlanCell) -> dict[str, object]:
    """Drive one episode with one policy; returns its row of ``plan_episodes.csv``.

    A crash of a planner on the risk map adds its trace (:mod:`.crash_trace`) under
    ``"crash"``.
    """
    from behavior_id.adapters.highway.planner_env import BehaviorEnv
    from behavior_id.adapters.highway.traffic_recording import ego_drives_itself, env_settings
    from behavior_id.studies.crash_trace import CrashRecorder

    scenario = cell.scenario
    setting = scenario.lane_change[cell.setting]
    prediction = PLANNERS.get(cell.policy, "behaviors")
    fixed = cell.policy != BEFORE_FIXES
    env = BehaviorEnv(scenario.env,
                      planner_config(scenario) if fixed else dict(scenario.env_config),
                      noise=scenario.noise[cell.noise].model(),
                      settings=env_settings(scenario, setting),
                      sensor_range=scenario.sensor_range,
                      risk=dataclasses.replace(scenario.risk, prediction=prediction,
                                               ego_controller=fixed),
                      shape=cell.shape, bank=scenario.bank, actors=scenario.actors,
                      duration=scenario.duration)
    obs, info = env.reset(seed=cell.seed)
    env.action_space.seed(cell.seed)
    highway, observer = env.highway, env.observer
    if cell.policy == "idm_mobil":  # the planner's top target speed, IDM/MOBIL's way
        ego_drives_itself(highway, float(np.max(highway.vehicle.target_speeds)))
    ego = highway.vehicle
    recorder = CrashRecorder(observer.dt, observer.lane_map.typical_width)
    idle = 1  # DiscreteMetaAction's IDLE
    speeds, lane_changes, lane = [], 0, ego.lane_index
    for _ in range(scenario.steps):
        if cell.policy in PLANNERS:
            action = planner_action(obs, highway, fixed)
            recorder.record(highway.time, action, ego, observer.ego_state, obs["risk_map"],
                            _as_predicted(info["tracks"], prediction))
        elif cell.policy == "idle":
            action = idle
        else:  # random; idm_mobil's driver ignores it
            action = int(env.action_space.sample())
        obs, _, terminated, truncated, info = env.step(action)
        ego = highway.vehicle
        speeds.append(float(ego.speed))
        if ego.lane_index[:2] == lane[:2] and ego.lane_index[2] != lane[2]:
            lane_changes += 1
        lane = ego.lane_index
        if terminated or truncated:
            break
    row: dict[str, object] = {
        "policy": cell.policy, "seed": cell.seed, "crashed": bool(ego.crashed),
        "mean_speed_mps": float(np.mean(speeds)), "lane_changes": lane_changes,
        "duration_s": len(speeds) * scenario.dt}
    if ego.crashed and cell.policy in PLANNERS:
        row["crash"] = _trace(recorder, cell, highway, observer, ego)
    env.close()
    return row


def _as_predicted(tracks: dict[str, np.ndarray], prediction: str) -> dict[str, np.ndarray]:
    """``info["tracks"]`` with the maneuver probabilities the planner's prediction used.

    Constant-velocity predictions take every track as going straight, whatever the bank says.
    """
    if prediction == "behaviors":
        return tracks
    n = len(tracks["vehicle_id"])
    return {**tracks, "p_straight": np.ones(n), "p_left": np.zeros(n), "p_right": np.zeros(n)}


def _trace(recorder: object, cell: PlanCell, highway: object, observer: object,
           ego: object) -> dict[str, object]:
    """The crash's trace row, JSON-ready: the vehicle hit is the nearest crashed other."""
    from behavior_id.adapters.highway.lanes import world_iso

    hit = [v for v in highway.road.vehicles if v is not ego and v.crashed]
    other = min(hit, key=lambda v: float(np.hypot(*(v.position - ego.position))),
                default=None)
    other_state = None if other is None else observer.lane_map.to_road(
        world_iso(other.position)[None])[0]
    row = recorder.trace(cell.policy, cell.seed, float(highway.time),
                         None if other is None else observer.vehicle_id(other), other, ego,
                         observer.ego_state, other_state)
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in row.items()}


def _mean_ci(values: np.ndarray) -> tuple[float, float, float]:
    mean = float(np.mean(values))
    if len(values) < 2 or np.all(values == values[0]):
        return mean, mean, mean
    low, high = stats.t.interval(0.95, len(values) - 1, loc=mean, scale=stats.sem(values))
    return mean, float(low), float(high)


def summarize(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per-policy statistics of the episodes.

    The crash rate with its Wilson 95 % interval, mean speed and lane changes with Student-t
    95 % intervals, and against ``mmae`` on the seeds both ran: the paired crash-rate
    difference ``mmae - policy`` with Newcombe's 95 % interval, the discordant seeds, and
    McNemar's exact one-sided p-value of ``mmae`` crashing less.
    """
    rows = []
    mmae = episodes[episodes["policy"] == "mmae"].set_index("seed")["crashed"]
    for policy, group in episodes.groupby("policy", sort=False):
        n, k = len(group), int(group["crashed"].sum())
        low, high = wilson(k, n)
        speed = _mean_ci(group["mean_speed_mps"].to_numpy())
        changes = _mean_ci(group["lane_changes"].to_numpy(dtype=float))
        paired: dict[str, float] = dict.fromkeys(PAIRED_COLUMNS, np.nan)
        crashed = group.set_index("seed")["crashed"]
        seeds = mmae.index.intersection(crashed.index)
        if policy != "mmae" and len(seeds):
            c = paired_difference(mmae[seeds].to_numpy(), crashed[seeds].to_numpy())
            paired = {"paired_seeds": c.n, "only_mmae_crashed": c.only_first,
                      "only_policy_crashed": c.only_second, "mmae_minus_policy": c.difference,
                      "mmae_minus_policy_low": c.low, "mmae_minus_policy_high": c.high,
                      "p_mmae_crashes_less": c.p_first_less}
        rows.append({"policy": policy, "episodes": n, "crashes": k, "crash_rate": k / n,
                     "crash_rate_low": low, "crash_rate_high": high,
                     "mean_speed_mps": speed[0], "mean_speed_mps_low": speed[1],
                     "mean_speed_mps_high": speed[2], "lane_changes": changes[0],
                     "lane_changes_low": changes[1], "lane_changes_high": changes[2],
                     **paired})
    return pd.DataFrame(rows)


def markdown(summary: pd.DataFrame) -> str:
    """The summary as a Markdown table."""
    lines = ["| policy | episodes | crash rate [95 % CI] | mean speed m/s [95 % CI] | "
             "lane changes / episode [95 % CI] | MMAE minus policy, paired [95 % CI] | "
             "p (MMAE crashes less, McNemar) |",
             "|---|---|---|---|---|---|---|"]
    for r in summary.itertuples():
        p = "-" if np.isnan(r.p_mmae_crashes_less) else f"{r.p_mmae_crashes_less:.3g}"
        d = "-" if np.isnan(r.mmae_minus_policy) else (
            f"{100 * r.mmae_minus_policy:+.0f} points [{100 * r.mmae_minus_policy_low:+.0f}, "
            f"{100 * r.mmae_minus_policy_high:+.0f}]")
        lines.append(
            f"| {r.policy} | {r.episodes} | {100 * r.crash_rate:.0f} % "
            f"[{100 * r.crash_rate_low:.0f}, {100 * r.crash_rate_high:.0f}] | "
            f"{r.mean_speed_mps:.1f} [{r.mean_speed_mps_low:.1f}, {r.mean_speed_mps_high:.1f}] | "
            f"{r.lane_changes:.1f} [{r.lane_changes_low:.1f}, {r.lane_changes_high:.1f}] | "
            f"{d} | {p} |")
    return "\n".join(lines) + "\n"


def crash_markdown(crashes: pd.DataFrame) -> str:
    """Crash causes per planner as a Markdown table (:data:`.crash_trace.CAUSES` order)."""
    policies = [p for p in PLANNERS if p in set(crashes["policy"])]
    if not policies:
        return "No planner crashed.\n"
    counts = crashes.groupby(["cause", "policy"]).size().unstack(fill_value=0)
    lines = ["| cause | " + " | ".join(policies) + " |",
             "|---|" + "---|" * len(policies)]
    for name in CAUSES:
        if name in counts.index:
            lines.append(f"| {name} | " + " | ".join(
                str(int(counts.loc[name].get(p, 0))) for p in policies) + " |")
    return "\n".join(lines) + "\n"


def run(scenario: Scenario, out_dir: str | Path, episodes: int, *, first_seed: int = 0,
        workers: int = 1,
        policies: Sequence[str] = POLICIES, setting: str | None = None,
        noise: str | None = None, progress: bool = True) -> pd.DataFrame:
    """Run every policy on seeds ``first_seed .. first_seed + episodes - 1``; write the results.

    Writes ``plan_episodes.csv``, ``plan_summary.csv``, ``plan_summary.md`` and ``plan.png``,
    and the planners' crash traces: ``plan_crashes.csv``, ``plan_crashes.md`` (causes per
    planner) and ``plan_crashes.png``.

    Args:
        scenario: The scenario.
        out_dir: Output folder.
        episodes: Episodes per policy.
        first_seed: Seed of the first episode.
        workers: Local worker processes.
        policies: Policies to compare (of :data:`POLICIES`).
        setting: Lane-change setting name (default the scenario's first).
        noise: Noise level name (default the scenario's first).
        progress: Show a progress bar.

    Returns:
        The summary table.
    """
    unknown = sorted(set(policies) - set(POLICIES))
    if unknown:
        raise ConfigError(f"unknown policy {unknown[0]!r} (known: {', '.join(POLICIES)})")
    names = [s.name for s in scenario.lane_change]
    levels = [n.name for n in scenario.noise]
    if setting is not None and setting not in names:
        raise ConfigError(f"unknown lane-change setting {setting!r} (known: {names})")
    if noise is not None and noise not in levels:
        raise ConfigError(f"unknown noise level {noise!r} (known: {levels})")
    s = names.index(setting) if setting else 0
    k = levels.index(noise) if noise else 0
    out = Path(out_dir)
    shape = shapes(scenario, out, progress)[names[s]]
    cells = [PlanCell(scenario, s, k, shape, policy, seed) for policy in policies
             for seed in range(first_seed, first_seed + episodes)]
    rows = run_cells(run_episode, cells, [cell_key(cell) for cell in cells],
                     out / ".plan_cells", workers=workers, desc=f"{scenario.scenario} plan",
                     unit="episode", progress=progress)
    table = pd.DataFrame(rows, columns=EPISODE_COLUMNS).assign(
        scenario=scenario.scenario, setting=names[s], noise=levels[k])
    write_csv(table, out / "plan_episodes.csv")
    summary = summarize(table)
    write_csv(summary, out / "plan_summary.csv")
    write_text(markdown(summary), out / "plan_summary.md")
    title = f"{scenario.scenario}: {episodes} episodes per policy"
    plot_plan(summary, out / "plan.png", title)
    crashes = pd.DataFrame([row["crash"] for row in rows if row.get("crash")],
                           columns=TRACE_COLUMNS)
    write_csv(crashes, out / "plan_crashes.csv")
    write_text(crash_markdown(crashes), out / "plan_crashes.md")
    plot_crashes(crashes, CAUSES, [p for p in PLANNERS if p in policies],
                 out / "plan_crashes.png",
                 f"{scenario.scenario}: planner crashes, {episodes} episodes per policy")
    return summary
