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

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.config.loading import ConfigError, build_from_file
from behavior_id.core.scoring.detection import DEFAULT_THRESHOLD
from behavior_id.core.tracking.bank_recipes import maneuver_models
from behavior_id.core.truth.synthetic_truth import measure, simulate
from behavior_id.studies.synthetic.study_loop import (
    MANEUVERS,
    BankFactory,
    bank_factory,
    check_noise,
    check_study,
    identify,
    noise_matrices,
    run_study,
)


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
        check_noise(self)
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be > 0; got {self.dt!r}")

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(Q (4, 4), R (2, 2), P0 (4, 4))``."""
        return noise_matrices(self)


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
    make = bank_factory(study, make_bank)
    weights, rows = identify(make(bank_models, dt, Q, R, x0, P0), z, times, truth_index, end,
                             study.threshold, truth)
    return times, weights, rows.assign(case=case.name, maneuver=maneuver)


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
    seeds = study.seeds if seeds is None else seeds
    names = [m.name for m in models(study)]
    return run_study(
        study, out_dir, seeds, progress, name="paper_stage1", run_cell=run_cell,
        model_names=lambda case: names,
        figure_title=lambda case, maneuver: (f"paper stage 1, case {case.name}: {maneuver} "
                                             f"(Q={case.Q}, R={case.R}, P0={case.P0})"),
        summary_title=f"paper stage 1: {seeds} runs per cell, threshold {study.threshold}")
