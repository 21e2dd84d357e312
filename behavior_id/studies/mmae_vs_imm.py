"""Classic MMAE, MMAE with the lock-out fix, and IMM, side by side on the same measurements.

The paper prefers classic MMAE to the Interacting Multiple Model filter because its filters run
independently. This study measures what that choice costs or gains in identification:

* ``mmae``: classic MMAE (weights in log space, no floor);
* ``mmae_floor``: MMAE with the weight floor ``floor`` (our lock-out fix);
* ``imm``: :class:`~behavior_id.core.imm.IMMBank` with ``stay`` on the diagonal of its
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

from behavior_id.atomic_io import write_csv, write_text
from behavior_id.config_loading import ConfigError, build_from_file, load_toml
from behavior_id.core.imm import IMMBank, transition_matrix
from behavior_id.core.mmae_bank import MMAEBank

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
                              "stage2": str(base / study.stage2)})


def factories(study: ComparisonStudy) -> dict[str, Callable[..., MMAEBank]]:
    """Estimator builders from ``(models, dt, Q, R, x0, P0)``."""
    return {
        "mmae": lambda *args: MMAEBank(*args),
        "mmae_floor": lambda *args: MMAEBank(*args, weight_floor=study.floor),
        "imm": lambda models, *args: IMMBank(
            models, *args, transition=transition_matrix(len(models), study.stay)),
    }


def _cells(study: ComparisonStudy) -> list[tuple[str, object, object, object]]:
    from behavior_id.studies import paper_stage1, paper_stage2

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
    return table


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
