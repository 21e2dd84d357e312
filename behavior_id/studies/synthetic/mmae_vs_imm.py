"""Classic MMAE, MMAE with the lock-out fix, and IMM, side by side on the same measurements.

The paper prefers classic MMAE to the Interacting Multiple Model filter because its filters run
independently. This study measures what that choice costs or gains in identification:

* ``mmae``: classic MMAE (weights in log space, no floor);
* ``mmae_floor``: MMAE with the weight floor ``floor`` (our lock-out fix);
* ``imm``: :class:`~behavior_id.core.filters.imm.IMMBank` with ``stay`` on the diagonal of its
  mode-transition matrix.

Each runs the cells of the stage 1 and stage 2 experiment files it names, on the same draws.
``comparison.csv`` has, per (stage, case, maneuver, estimator), the share identified, the median
detection time, the median position RMSE of the combined estimate, and for straight runs the
share of runs whose largest lane-change weight ever exceeded the threshold (a false alarm).
Compute cost per vehicle-step is measured by ``behavior-id benchmark``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from behavior_id.config.loading import ConfigError, build_from_file, load_toml
from behavior_id.core.filters.imm import IMMBank, transition_matrix
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.runtime.atomic_io import write_csv, write_text

ESTIMATORS = ("mmae", "mmae_floor", "imm")
COLUMNS = ["stage", "case", "maneuver", "estimator", "runs", "identified_pct", "median_s",
           "position_rmse_m", "false_alarm_pct"]


@dataclass(frozen=True)
class ComparisonStudy:
    """The experiment file ``experiments/mmae_vs_imm.toml``.

    Attributes:
        study: Must be ``"mmae_vs_imm"``.
        stage1: Path of the stage 1 experiment file (relative to this file's folder).
        stage1_cases: Its cases to run.
        stage2: Path of the stage 2 experiment file.
        stage2_cases: Its cases to run.
        floor: Weight floor of ``mmae_floor``.
        stay: IMM's probability of staying in a mode per step.
        seeds: Runs per cell.
        traffic: ``summary.csv`` files of traffic scenarios run with the bank variants
            ``paper``, ``floor``, ``imm``, ``lane_target`` and ``lane_target_imm``
            (``behavior-id run scenarios/<name>.toml``), relative to this file's folder; the
            study sets them side by side in ``traffic.csv`` and ``traffic.md``. A missing file
            is an error.
        description: Free text.
    """

    study: str
    stage1: str
    stage1_cases: tuple[str, ...]
    stage2: str
    stage2_cases: tuple[str, ...]
    floor: float = 1e-3
    stay: float = 0.99
    seeds: int = 100
    traffic: tuple[str, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if self.study != "mmae_vs_imm":
            raise ValueError(f"study must be 'mmae_vs_imm'; got {self.study!r}")
        if not 0 < self.floor < 1 / 3:
            raise ValueError(f"floor must be in (0, 1/3); got {self.floor!r}")
        if not 0 < self.stay <= 1:
            raise ValueError(f"stay must be in (0, 1]; got {self.stay!r}")
        if self.seeds < 1:
            raise ValueError(f"seeds must be >= 1; got {self.seeds!r}")


def load(path: str | Path, data: dict) -> ComparisonStudy:
    """Build the study from a parsed experiment file, rejecting unknown keys."""
    study = build_from_file(ComparisonStudy, path, data)
    base = Path(path).parent
    return ComparisonStudy(**{**study.__dict__, "stage1": str(base / study.stage1),
                              "stage2": str(base / study.stage2),
                              "traffic": tuple(str(base / t) for t in study.traffic)})


def factories(study: ComparisonStudy) -> dict[str, Callable[..., MMAEBank]]:
    """Estimator builders from ``(models, dt, Q, R, x0, P0)``."""
    return {
        "mmae": lambda *args: MMAEBank(*args),
        "mmae_floor": lambda *args: MMAEBank(*args, weight_floor=study.floor),
        "imm": lambda models, *args: IMMBank(
            models, *args, transition=transition_matrix(len(models), study.stay)),
    }


def _cells(study: ComparisonStudy) -> list[tuple[str, object, object, object]]:
    from behavior_id.studies.synthetic import paper_stage1, paper_stage2

    out = []
    for stage, module, path, names in (("stage1", paper_stage1, study.stage1,
                                        study.stage1_cases),
                                       ("stage2", paper_stage2, study.stage2,
                                        study.stage2_cases)):
        experiment = module.load(path, load_toml(path))
        by_name = {case.name: case for case in experiment.cases}
        for name in names:
            if name not in by_name:
                raise ConfigError(f"{stage}_cases: unknown case {name!r} in {path}")
            out.append((stage, module, experiment, by_name[name]))
    return out


def run(study: ComparisonStudy, out_dir: str | Path, *, seeds: int | None = None,
        progress: bool = True) -> pd.DataFrame:
    """Run every estimator on every cell; write ``comparison.csv`` and ``comparison.md``."""
    seeds = study.seeds if seeds is None else seeds
    rows = []
    grid = [(cell, maneuver) for cell in _cells(study) for maneuver in cell[2].maneuvers]
    builders = factories(study)
    for (stage, module, experiment, case), maneuver in tqdm(
            grid, desc="mmae_vs_imm", unit="cell", disable=not progress):
        for name in ESTIMATORS:
            _, weights, runs = module.run_cell(experiment, case, maneuver, seeds, builders[name])
            detected = runs["detected"]
            false_alarm = np.nan
            if maneuver == "straight":
                false_alarm = 100.0 * float(np.mean(weights[:, 1:, 1:].max(axis=(1, 2))
                                                    > experiment.threshold))
            rows.append({"stage": stage, "case": case.name, "maneuver": maneuver,
                         "estimator": name, "runs": seeds,
                         "identified_pct": 100.0 * float(detected.mean()),
                         "median_s": float(runs.loc[detected, "detection_s"].median()),
                         "position_rmse_m": float(runs["position_rmse_m"].median()),
                         "false_alarm_pct": false_alarm})
    table = pd.DataFrame(rows, columns=COLUMNS)
    out = Path(out_dir)
    write_csv(table, out / "comparison.csv")
    write_text(markdown(table), out / "comparison.md")
    if study.traffic:
        side_by_side = traffic_table(study.traffic)
        write_csv(side_by_side, out / "traffic.csv")
        write_text(traffic_markdown(side_by_side), out / "traffic.md")
    return table


#: Traffic bank variants by (models, estimator).
TRAFFIC_VARIANTS = {("sinusoid", "mmae"): "paper", ("sinusoid", "mmae_floor"): "floor",
                    ("sinusoid", "imm"): "imm", ("lane_target", "mmae_floor"): "lane_target",
                    ("lane_target", "imm"): "lane_target_imm"}
TRAFFIC_COLUMNS = ["scenario", "setting", "noise", "models", "estimator", "variant", "events",
                   "identified_pct", "before_crossing_pct", "median_latency_s",
                   "false_alarms_per_vehicle_min", "position_rmse_m"]


def traffic_table(paths: tuple[str, ...]) -> pd.DataFrame:
    """The estimators side by side on traffic, from the scenarios' ``summary.csv`` files.

    Raises:
        ConfigError: If a file is missing or lacks one of the variants.
    """
    rows = []
    for path in paths:
        if not Path(path).is_file():
            raise ConfigError(f"traffic: {path}: no such file (run the scenario first: "
                              f"behavior-id run scenarios/<name>.toml)")
        summary = pd.read_csv(path)
        summary = summary[summary["maneuver"] == "all"]
        if "truth" in summary.columns:  # the simulator's intent, as before positions were
            summary = summary[summary["truth"] == "intent"]
        missing = sorted(set(TRAFFIC_VARIANTS.values()) - set(summary["variant"]))
        if missing:
            raise ConfigError(f"traffic: {path} has no rows of variant {missing[0]!r}")
        by_variant = summary.set_index(["setting", "noise", "variant"])
        for setting, noise in dict.fromkeys(zip(summary["setting"], summary["noise"],
                                                strict=True)):
            for (models, estimator), variant in TRAFFIC_VARIANTS.items():
                row = by_variant.loc[(setting, noise, variant)]
                rows.append({**row.to_dict(), "setting": setting, "noise": noise,
                             "variant": variant, "models": models, "estimator": estimator})
    table = pd.DataFrame(rows)
    return table[TRAFFIC_COLUMNS].reset_index(drop=True)


def traffic_markdown(table: pd.DataFrame) -> str:
    """The traffic comparison as Markdown, one row per scenario, setting and noise level.

    Per estimator: identified before the crossing [%], median latency [s], false alarms per
    vehicle-minute and position RMSE [m].
    """
    keys = list(TRAFFIC_VARIANTS)
    head = " | ".join(f"{m} {e}" for m, e in keys)
    lines = [f"| scenario | setting | noise | {head} |", "|---|---|---|" + "---|" * len(keys)]
    for (scenario, setting, noise), group in table.groupby(["scenario", "setting", "noise"],
                                                           sort=False):
        cells = []
        for models, estimator in keys:
            r = group[(group["models"] == models) & (group["estimator"] == estimator)].iloc[0]
            latency = "-" if np.isnan(r["median_latency_s"]) else f"{r['median_latency_s']:.2g}"
            cells.append(f"{r['before_crossing_pct']:.0f} %, {latency} s, "
                         f"{r['false_alarms_per_vehicle_min']:.2f}/min, "
                         f"{r['position_rmse_m']:.3f} m")
        lines.append(f"| {scenario} | {setting} | {noise} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def markdown(table: pd.DataFrame) -> str:
    """One row per cell, the three estimators side by side."""
    lines = ["| stage | case | maneuver | " + " | ".join(
        f"{e}: identified %, median s, RMSE m" for e in ESTIMATORS) + " |",
        "|---|---|---|" + "---|" * len(ESTIMATORS)]
    for (stage, case, maneuver), group in table.groupby(["stage", "case", "maneuver"],
                                                        sort=False):
        cells = []
        for e in ESTIMATORS:
            r = group[group["estimator"] == e].iloc[0]
            median = "-" if np.isnan(r["median_s"]) else f"{r['median_s']:.1f}"
            fa = "" if np.isnan(r["false_alarm_pct"]) else f", FA {r['false_alarm_pct']:.0f} %"
            cells.append(f"{r['identified_pct']:.0f}, {median}, {r['position_rmse_m']:.3f}{fa}")
        lines.append(f"| {stage} | {case} | {maneuver} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
