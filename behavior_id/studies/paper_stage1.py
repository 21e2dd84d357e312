"""The paper's first-stage synthetic study, reproduced with Monte Carlo over seeds.

Truth comes from the motion models themselves (optionally with process noise), measurements
add white Gaussian noise, and a three-model bank (straight, left, right) identifies the
maneuver, which starts at a known position (``start = 0``) as the paper assumes.

Random numbers: run ``seed`` draws its standard-normal measurement and process noise from
``numpy.random.default_rng(seed)``. The same draws, scaled by each case's Cholesky factors, serve
every case and maneuver (common random numbers), so differences between cells come from the
cells, not from the draws.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from behavior_id.config.loading import ConfigError, build_from_file
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.lane_change import JACOBIANS
from behavior_id.core.scoring.detection import DEFAULT_THRESHOLD, detection_time, first_argmax_time
from behavior_id.core.tracking.bank_recipes import maneuver_models
from behavior_id.core.tracking.maneuver_bank import diagonal
from behavior_id.core.truth.synthetic_truth import measure, simulate
from behavior_id.runtime.atomic_io import write_csv
from behavior_id.study_figures import plot_summary, plot_weights

MANEUVERS = ("straight", "left", "right")
#: Builds an estimator (an MMAEBank or a subclass) from ``(models, dt, Q, R, x0, P0)``.
BankFactory = Callable[..., MMAEBank]
SUMMARY_COLUMNS = ["case", "maneuver", "runs", "identified_pct", "median_s", "p10_s", "p90_s",
                   "first_argmax_median_s", "majority_median_s"]
#: The threshold of the ``majority`` columns: the true weight holds a lasting majority.
MAJORITY = 0.5


@dataclass(frozen=True)
class NoiseCase:
    """One cell of the study: filter noise settings and whether the truth carries them.

    Attributes:
        name: Case name used in the tables.
        Q: Process noise: ``q`` for ``q I`` or the 4 diagonal entries, in the state's units
            squared ([m^2], [m^2/s^2], ...).
        R: Measurement noise: ``r`` for ``r I`` or the 2 diagonal entries [m^2].
        P0: Initial covariance: ``p`` for ``p I`` or the 4 diagonal entries.
        truth_process_noise: The truth carries process noise ``N(0, Q)`` each step.
        dt: Sampling time override [s] (default: the study's).
    """

    name: str
    Q: float | tuple[float, ...]
    R: float | tuple[float, ...]
    P0: float | tuple[float, ...]
    truth_process_noise: bool = False
    dt: float | None = None

    def __post_init__(self) -> None:
        diagonal("Q", self.Q, 4)
        if np.any(np.diag(diagonal("R", self.R, 2)) <= 0):
            raise ValueError(f"R must be > 0; got {self.R!r}")
        diagonal("P0", self.P0, 4)
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be > 0; got {self.dt!r}")

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(Q (4, 4), R (2, 2), P0 (4, 4))``."""
        return diagonal("Q", self.Q, 4), diagonal("R", self.R, 2), diagonal("P0", self.P0, 4)


@dataclass(frozen=True)
class Stage1Study:
    """The experiment file ``experiments/paper_stage1.toml``.

    Attributes:
        study: Must be ``"paper_stage1"``.
        cases: The noise cases; the paper's first setting is named ``baseline``.
        description: Free text.
        dt: Sampling time T [s] (the paper does not state it).
        duration: Run length [s].
        lane_width: Lane width w [m] (the paper does not state it).
        length: Lane-change length L [m].
        x0: Initial state of truth and filters ``(x, vx, y, vy)``.
        seeds: Monte Carlo runs per cell (seeds ``0 .. seeds - 1``).
        threshold: Detection threshold on the true model's weight.
        maneuvers: Which maneuvers to simulate.
        weight_floor: Bank weight floor (0: classic MMAE).
        jacobian_form: ``"exact"`` or the paper's ``"printed"`` Jacobian.
        figure_cases: Cases that get a weights-against-time PNG per maneuver.
        mirrored_draws: Whether the right lane change sees the left one's draws mirrored (y and
            vy negated), so the two are exact mirror images; otherwise every maneuver sees the
            same draws.
    """

    study: str
    cases: tuple[NoiseCase, ...]
    description: str = ""
    dt: float = 0.1
    duration: float = 15.0
    lane_width: float = 3.7
    length: float = 150.0
    x0: tuple[float, ...] = (0.0, 10.0, 0.0, 0.0)
    seeds: int = 100
    threshold: float = DEFAULT_THRESHOLD
    maneuvers: tuple[str, ...] = MANEUVERS
    weight_floor: float = 0.0
    jacobian_form: str = "exact"
    figure_cases: tuple[str, ...] = ("baseline",)
    mirrored_draws: bool = False

    def __post_init__(self) -> None:
        if self.study != "paper_stage1":
            raise ValueError(f"study must be 'paper_stage1'; got {self.study!r}")
        for name in ("dt", "duration", "length"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0; got {value!r}")
        if not (np.isfinite(self.lane_width) and self.lane_width >= 0):
            raise ValueError(f"lane_width must be >= 0; got {self.lane_width!r}")
        if len(self.x0) != 4:
            raise ValueError(f"x0 must have 4 entries (x, vx, y, vy); got {self.x0!r}")
        check_study(self)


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


def load(path: str | Path, data: dict) -> Stage1Study:
    """Build the study from a parsed experiment file, rejecting unknown keys."""
    return build_from_file(Stage1Study, path, data)


def models(study: Stage1Study) -> list:
    """The bank's models, in weight-column order: straight, left, right."""
    return maneuver_models(study.lane_width, study.length, study.jacobian_form)


def run_cell(study: Stage1Study, case: NoiseCase, maneuver: str, seeds: int,
             make_bank: BankFactory | None = None
             ) -> tuple[np.ndarray, np.ndarray, pd.DataFrame]:
    """Run every seed of one (case, maneuver) cell as one batched bank.

    Args:
        study, case, maneuver, seeds: The cell.
        make_bank: Builds the estimator from ``(models, dt, Q, R, x0, P0)``; default the
            study's MMAE bank.

    Returns:
        The sample times ``(T,)``, weight histories ``(seeds, T, 3)`` and one table row per run.
    """
    dt = case.dt if case.dt is not None else study.dt
    steps = round(study.duration / dt)
    if not np.isclose(steps * dt, study.duration):
        raise ConfigError(f"case {case.name!r}: duration {study.duration} is not a whole "
                          f"number of steps of dt = {dt}")
    Q, R, P0 = case.matrices()
    bank_models = models(study)
    truth_index = [m.name for m in bank_models].index(maneuver)
    draws = [np.random.default_rng(seed) for seed in range(seeds)]
    measurement_eps = np.stack([rng.standard_normal((steps, 2)) for rng in draws])
    process_eps = np.stack([rng.standard_normal((steps, 4)) for rng in draws])
    if study.mirrored_draws and maneuver == "right":  # the left run's draws, mirrored
        measurement_eps[..., 1] *= -1.0
        process_eps[..., 2:] *= -1.0
    process = process_eps @ np.linalg.cholesky(Q).T if case.truth_process_noise else None
    x0 = np.broadcast_to(np.asarray(study.x0), (seeds, 4))
    truth = simulate(bank_models[truth_index].params, x0, steps, dt, process)
    z = measure(truth[:, 1:], measurement_eps @ np.linalg.cholesky(R).T)

    times = np.arange(steps + 1) * dt
    # the maneuver ends when the truth has covered L past its start (or with the run)
    if maneuver == "straight":
        end = np.full(seeds, times[-1])
    else:
        over = truth[:, :, 0] - study.x0[0] > study.length
        end = np.where(over.any(axis=1), times[np.argmax(over, axis=1)], times[-1])
    make = make_bank or (lambda *args: MMAEBank(*args, weight_floor=study.weight_floor))
    weights, rows = identify(make(bank_models, dt, Q, R, x0, P0), z, times, truth_index, end,
                             study.threshold, truth)
    return times, weights, rows.assign(case=case.name, maneuver=maneuver)


RUN_COLUMNS = ["case", "maneuver", "seed", "detected", "detection_s", "first_argmax_s",
               "majority_s", "final_weight"]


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


def run(study: Stage1Study, out_dir: str | Path, *, seeds: int | None = None,
        progress: bool = True) -> pd.DataFrame:
    """Run the whole study and write its tables and figures into ``out_dir``.

    Writes ``detection_times.csv`` (one row per run), ``summary.csv``, ``summary.png`` and, for
    each case in ``figure_cases``, ``weights_<case>_<maneuver>.png``.

    Args:
        study: The study.
        out_dir: Output folder.
        seeds: Override of the number of runs per cell.
        progress: Show a progress bar.

    Returns:
        The summary table.
    """
    out = Path(out_dir)
    seeds = study.seeds if seeds is None else seeds
    cells = [(case, maneuver) for case in study.cases for maneuver in study.maneuvers]
    tables = []
    for case, maneuver in tqdm(cells, desc="paper_stage1", unit="cell", disable=not progress):
        times, weights, rows = run_cell(study, case, maneuver, seeds)
        tables.append(rows)
        if case.name in study.figure_cases:
            title = (f"paper stage 1, case {case.name}: {maneuver} "
                     f"(Q={case.Q}, R={case.R}, P0={case.P0})")
            plot_weights(times, weights, [m.name for m in models(study)], title,
                         out / f"weights_{case.name}_{maneuver}.png",
                         marks={"detected (run 0)": rows["detection_s"].iloc[0]})
    runs = pd.concat(tables, ignore_index=True)
    summary = summarize(runs)
    write_csv(runs[RUN_COLUMNS], out / "detection_times.csv")
    write_csv(summary, out / "summary.csv")
    plot_summary(summary, out / "summary.png",
                 f"paper stage 1: {seeds} runs per cell, threshold {study.threshold}")
    return summary
