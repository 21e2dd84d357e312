"""The value of behavior identification to a planner, measured (``behavior-id plan``).

Four policies drive the ego of a scenario's traffic, on the same seeds:

* ``mmae``: the risk-aware planner (:mod:`behavior_id.core.risk.risk_aware_planner`) on the risk map
  of the MMAE behavior predictions;
* ``constant_velocity``: the same planner on constant-velocity predictions (behavior
  identification switched off, :attr:`~behavior_id.core.risk.pair_risk.RiskSettings.prediction`);
* ``idle``: highway-env's IDLE meta-action at every step;
* ``random``: a uniformly random meta-action at every step (``action_space`` seeded from the
  episode's seed).

Each episode runs in a :class:`~behavior_id.adapters.highway.planner_env.BehaviorEnv` built from the
scenario (its environment, configuration, frequency, duration, one lane-change setting and one
noise level) and records whether the ego crashed, its mean speed and its lane changes.
Episodes run in parallel on a local process pool (:mod:`behavior_id.runtime.cell_pool`); the
tables do not depend on the number of workers. Each finished episode is kept in
``<out>/.plan_cells/``, keyed by a hash of everything that determines it (the scenario, the
cell and the package's source code), so a run that is killed and restarted skips its finished
episodes, and a code change starts afresh.

The summary gives, per policy, the crash rate with its Wilson 95 % interval, the mean speed
and lane changes per episode with Student-t 95 % intervals, and one-sided Fisher exact tests
of the MMAE planner crashing less than each other policy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from behavior_id.config.loading import ConfigError
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape
from behavior_id.reporting.policy_figures import plot_plan
from behavior_id.runtime.atomic_io import write_csv, write_text
from behavior_id.runtime.cell_pool import cell_key, run_cells
from behavior_id.studies.traffic import Scenario, shapes

POLICIES = ("mmae", "constant_velocity", "idle", "random")
EPISODE_COLUMNS = ["policy", "seed", "crashed", "mean_speed_mps", "lane_changes", "duration_s"]


@dataclasses.dataclass(frozen=True)
class PlanCell:
    """One episode to run: everything a worker process needs."""

    scenario: Scenario
    setting: int
    noise: int
    shape: LaneChangeShape
    policy: str
    seed: int


def run_episode(cell: PlanCell) -> dict[str, object]:
    """Drive one episode with one policy; returns its row of ``plan_episodes.csv``."""
    from behavior_id.adapters.highway.planner_env import BehaviorEnv
    from behavior_id.adapters.highway.traffic_recording import env_settings
    from behavior_id.core.risk.risk_aware_planner import choose_action

    scenario = cell.scenario
    setting = scenario.lane_change[cell.setting]
    prediction = "constant_velocity" if cell.policy == "constant_velocity" else "behaviors"
    env = BehaviorEnv(scenario.env, scenario.env_config,
                      noise=scenario.noise[cell.noise].model(),
                      settings=env_settings(scenario, setting),
                      sensor_range=scenario.sensor_range,
                      risk=dataclasses.replace(scenario.risk, prediction=prediction),
                      shape=cell.shape, bank=scenario.bank, actors=scenario.actors,
                      duration=scenario.duration)
    obs, _ = env.reset(seed=cell.seed)
    env.action_space.seed(cell.seed)
    ego = env.highway.vehicle
    idle = 1  # DiscreteMetaAction's IDLE
    speeds, lane_changes, lane = [], 0, ego.lane_index
    for _ in range(scenario.steps):
        if cell.policy in ("mmae", "constant_velocity"):
            risk_map = obs["risk_map"]
            action = choose_action(risk_map["p_collision"], risk_map["horizon"],
                                   obs["action_mask"])
        elif cell.policy == "idle":
            action = idle
        else:
            action = int(env.action_space.sample())
        obs, _, terminated, truncated, _ = env.step(action)
        ego = env.highway.vehicle
        speeds.append(float(ego.speed))
        if ego.lane_index[:2] == lane[:2] and ego.lane_index[2] != lane[2]:
            lane_changes += 1
        lane = ego.lane_index
        if terminated or truncated:
            break
    env.close()
    return {"policy": cell.policy, "seed": cell.seed, "crashed": bool(ego.crashed),
            "mean_speed_mps": float(np.mean(speeds)), "lane_changes": lane_changes,
            "duration_s": len(speeds) * scenario.dt}


def _mean_ci(values: np.ndarray) -> tuple[float, float, float]:
    mean = float(np.mean(values))
    if len(values) < 2 or np.all(values == values[0]):
        return mean, mean, mean
    low, high = stats.t.interval(0.95, len(values) - 1, loc=mean, scale=stats.sem(values))
    return mean, float(low), float(high)


def summarize(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per-policy statistics of the episodes.

    The crash rate with its Wilson 95 % interval, mean speed and lane changes with Student-t
    95 % intervals, and the one-sided Fisher exact p-value of ``mmae`` crashing less than that
    policy.
    """
    rows = []
    mmae = episodes[episodes["policy"] == "mmae"]
    for policy, group in episodes.groupby("policy", sort=False):
        n, k = len(group), int(group["crashed"].sum())
        ci = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
        speed = _mean_ci(group["mean_speed_mps"].to_numpy())
        changes = _mean_ci(group["lane_changes"].to_numpy(dtype=float))
        p_value = np.nan
        if len(mmae) and policy != "mmae":
            a = int(mmae["crashed"].sum())
            table = [[a, len(mmae) - a], [k, n - k]]
            p_value = float(stats.fisher_exact(table, alternative="less").pvalue)
        rows.append({"policy": policy, "episodes": n, "crashes": k, "crash_rate": k / n,
                     "crash_rate_low": ci.low, "crash_rate_high": ci.high,
                     "mean_speed_mps": speed[0], "mean_speed_mps_low": speed[1],
                     "mean_speed_mps_high": speed[2], "lane_changes": changes[0],
                     "lane_changes_low": changes[1], "lane_changes_high": changes[2],
                     "p_mmae_crashes_less": p_value})
    return pd.DataFrame(rows)


def markdown(summary: pd.DataFrame) -> str:
    """The summary as a Markdown table."""
    lines = ["| policy | episodes | crash rate [95 % CI] | mean speed m/s [95 % CI] | "
             "lane changes / episode [95 % CI] | p (MMAE crashes less) |",
             "|---|---|---|---|---|---|"]
    for r in summary.itertuples():
        p = "-" if np.isnan(r.p_mmae_crashes_less) else f"{r.p_mmae_crashes_less:.3g}"
        lines.append(
            f"| {r.policy} | {r.episodes} | {100 * r.crash_rate:.0f} % "
            f"[{100 * r.crash_rate_low:.0f}, {100 * r.crash_rate_high:.0f}] | "
            f"{r.mean_speed_mps:.1f} [{r.mean_speed_mps_low:.1f}, {r.mean_speed_mps_high:.1f}] | "
            f"{r.lane_changes:.1f} [{r.lane_changes_low:.1f}, {r.lane_changes_high:.1f}] | "
            f"{p} |")
    return "\n".join(lines) + "\n"


def run(scenario: Scenario, out_dir: str | Path, episodes: int, *, workers: int = 1,
        policies: Sequence[str] = POLICIES, setting: str | None = None,
        noise: str | None = None, progress: bool = True) -> pd.DataFrame:
    """Run every policy on seeds ``0 .. episodes - 1`` and write the tables and the figure.

    Writes ``plan_episodes.csv``, ``plan_summary.csv``, ``plan_summary.md`` and ``plan.png``.

    Args:
        scenario: The scenario.
        out_dir: Output folder.
        episodes: Episodes per policy.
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
             for seed in range(episodes)]
    rows = run_cells(run_episode, cells, [cell_key(cell) for cell in cells],
                     out / ".plan_cells", workers=workers, desc=f"{scenario.scenario} plan",
                     unit="episode", progress=progress)
    table = pd.DataFrame(rows, columns=EPISODE_COLUMNS).assign(
        scenario=scenario.scenario, setting=names[s], noise=levels[k])
    write_csv(table, out / "plan_episodes.csv")
    summary = summarize(table)
    write_csv(summary, out / "plan_summary.csv")
    write_text(markdown(summary), out / "plan_summary.md")
    plot_plan(summary, out / "plan.png", f"{scenario.scenario}: {episodes} episodes per policy")
    return summary
