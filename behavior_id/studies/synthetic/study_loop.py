"""The loop the synthetic studies share: (case, maneuver) cells, a batched bank, scores, tables.

Each study (:mod:`.paper_stage1`, :mod:`.paper_stage2`) brings its truth and measurements in a
``run_cell(study, case, maneuver, seeds)``; the rest is here: checking the shared fields of an
experiment file, stepping the bank of all seeds of a cell and scoring each run
(:func:`identify`), the summary per cell (:func:`summarize`), and the study loop itself
(:func:`run_study`), which writes ``detection_times.csv``, ``summary.csv``, ``summary.png`` and
the weight figures of the figure cases. :mod:`.asymmetry` and :mod:`.mmae_vs_imm` run the
stages' cells with other settings or other estimators (``make_bank``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.lane_change import JACOBIANS
from behavior_id.core.scoring.detection import detection_time, first_argmax_time
from behavior_id.core.tracking.maneuver_bank import diagonal
from behavior_id.reporting.study_figures import plot_summary, plot_weights
from behavior_id.runtime.atomic_io import write_csv

MANEUVERS = ("straight", "left", "right")
#: Builds an estimator (an MMAEBank or a subclass) from ``(models, dt, Q, R, x0, P0)``.
BankFactory = Callable[..., MMAEBank]
#: One cell of a study: ``(study, case, maneuver, seeds)`` to the sample times ``(T,)``, the
#: weight histories ``(seeds, T, M)`` and one row per run.
CellRunner = Callable[[Any, Any, str, int], tuple[np.ndarray, np.ndarray, pd.DataFrame]]
SUMMARY_COLUMNS = ["case", "maneuver", "runs", "identified_pct", "median_s", "p10_s", "p90_s",
                   "first_argmax_median_s", "majority_median_s"]
RUN_COLUMNS = ["case", "maneuver", "seed", "detected", "detection_s", "first_argmax_s",
               "majority_s", "final_weight"]
#: The threshold of the ``majority`` columns: the true weight holds a lasting majority.
MAJORITY = 0.5


def check_noise(case: object) -> None:
    """Checks of a case's filter noise: ``Q`` and ``P0`` of 4 entries, ``R`` of 2, all > 0.

    Raises:
        ValueError: Naming the bad field and its value.
    """
    diagonal("Q", case.Q, 4)
    if np.any(np.diag(diagonal("R", case.R, 2)) <= 0):
        raise ValueError(f"R must be > 0; got {case.R!r}")
    diagonal("P0", case.P0, 4)


def noise_matrices(case: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A case's ``(Q (4, 4), R (2, 2), P0 (4, 4))``."""
    return diagonal("Q", case.Q, 4), diagonal("R", case.R, 2), diagonal("P0", case.P0, 4)


def check_study(study: object) -> None:
    """Checks shared by the synthetic studies: seeds, threshold, maneuvers, Jacobian, cases.

    Raises:
        ValueError: Naming the first bad field and its value.
    """
    if study.seeds < 1:
        raise ValueError(f"seeds must be >= 1; got {study.seeds!r}")
    if not 0 < study.threshold < 1:
        raise ValueError(f"threshold must be in (0, 1); got {study.threshold!r}")
    for maneuver in study.maneuvers:
        if maneuver not in MANEUVERS:
            raise ValueError(f"maneuvers: unknown maneuver {maneuver!r} "
                             f"(known: {', '.join(MANEUVERS)})")
    if study.jacobian_form not in JACOBIANS:
        raise ValueError(f"jacobian_form must be one of {JACOBIANS}; "
                         f"got {study.jacobian_form!r}")
    names = [case.name for case in study.cases]
    if not names or len(set(names)) != len(names):
        raise ValueError(f"cases must be non-empty with unique names; got {names!r}")
    for name in study.figure_cases:
        if name not in names:
            raise ValueError(f"figure_cases: unknown case {name!r} (cases: {names})")


def bank_factory(study: object, make_bank: BankFactory | None) -> BankFactory:
    """``make_bank``, or by default the study's MMAE bank (with its weight floor)."""
    return make_bank or (lambda *args: MMAEBank(*args, weight_floor=study.weight_floor))


def identify(bank: MMAEBank, z: np.ndarray, times: np.ndarray, truth_index: int,
             end: np.ndarray, threshold: float, truth: np.ndarray
             ) -> tuple[np.ndarray, pd.DataFrame]:
    """Step a bank of ``n`` runs through measurements ``z (n, T, 2)`` and score each run.

    The maneuver starts at t = 0 and ends at ``end (n,)`` [s].

    Returns:
        Weight histories ``(n, T + 1, M)`` and one row per run: ``seed``, ``detected``,
        ``detection_s``, ``first_argmax_s``, ``majority_s``, ``final_weight``, and
        ``position_rmse_m``, the RMSE of the combined position estimate against ``truth``
        ``(n, T + 1, 4)`` over the ``T`` steps.
    """
    n, steps = z.shape[:2]
    weights = np.empty((n, steps + 1, bank.n_models))
    weights[:, 0] = bank.weights
    squared = np.zeros(n)
    for k in range(steps):
        bank.step(z[:, k])
        weights[:, k + 1] = bank.weights
        squared += np.sum((bank.x[:, [0, 2]] - truth[:, k + 1, [0, 2]]) ** 2, axis=1)
    detected = detection_time(times, weights, truth_index, 0.0, end, threshold)
    first = first_argmax_time(times, weights, truth_index, 0.0, end)
    majority = detection_time(times, weights, truth_index, 0.0, end, MAJORITY)
    rows = pd.DataFrame({
        "seed": np.arange(n), "detected": np.isfinite(detected),
        "detection_s": np.round(detected, 9), "first_argmax_s": np.round(first, 9),
        "majority_s": np.round(majority, 9), "final_weight": weights[:, -1, truth_index],
        "position_rmse_m": np.sqrt(squared / steps),
    })
    return weights, rows


def summarize(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (case, maneuver): share identified and latency quantiles of the identified."""
    def cell(group: pd.DataFrame) -> pd.Series:
        t = group.loc[group["detected"], "detection_s"]
        quantiles = np.percentile(t, [50, 10, 90]) if len(t) else [np.nan] * 3
        return pd.Series({
            "runs": len(group), "identified_pct": 100.0 * group["detected"].mean(),
            "median_s": quantiles[0], "p10_s": quantiles[1], "p90_s": quantiles[2],
            "first_argmax_median_s": group["first_argmax_s"].median(),
            "majority_median_s": group["majority_s"].median(),
        })
    order = runs[["case", "maneuver"]].drop_duplicates()
    table = [{"case": c, "maneuver": m, **cell(runs[(runs.case == c) & (runs.maneuver == m)])}
             for c, m in order.itertuples(index=False)]
    out = pd.DataFrame(table, columns=SUMMARY_COLUMNS)
    out["runs"] = out["runs"].astype(int)
    return out


def run_study(study: object, out_dir: str | Path, seeds: int, progress: bool, *, name: str,
              run_cell: CellRunner, model_names: Callable[[Any], list[str]],
              figure_title: Callable[[Any, str], str], summary_title: str) -> pd.DataFrame:
    """Run every (case, maneuver) cell of a study and write its tables and figures.

    Writes ``detection_times.csv`` (one row per run), ``summary.csv``, ``summary.png`` and, for
    each case in ``figure_cases``, ``weights_<case>_<maneuver>.png`` into ``out_dir``.

    Args:
        study: The study (its ``cases``, ``maneuvers``, ``figure_cases``).
        out_dir: Output folder.
        seeds: Runs per cell.
        progress: Show a progress bar.
        name: The progress bar's label.
        run_cell: The study's cell.
        model_names: A case's bank model names, in weight-column order.
        figure_title: The title of a case's and maneuver's weights figure.
        summary_title: The title of ``summary.png``.

    Returns:
        The summary table.
    """
    out = Path(out_dir)
    cells = [(case, maneuver) for case in study.cases for maneuver in study.maneuvers]
    tables = []
    for case, maneuver in tqdm(cells, desc=name, unit="cell", disable=not progress):
        times, weights, rows = run_cell(study, case, maneuver, seeds)
        tables.append(rows)
        if case.name in study.figure_cases:
            plot_weights(times, weights, model_names(case), figure_title(case, maneuver),
                         out / f"weights_{case.name}_{maneuver}.png",
                         marks={"detected (run 0)": rows["detection_s"].iloc[0]})
    runs = pd.concat(tables, ignore_index=True)
    summary = summarize(runs)
    write_csv(runs[RUN_COLUMNS], out / "detection_times.csv")
    write_csv(summary, out / "summary.csv")
    plot_summary(summary, out / "summary.png", summary_title)
    return summary
