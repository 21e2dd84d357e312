"""The paper's second stage: the MMAE bank against truth from single-track vehicle dynamics.

Truth comes from commonroad-vehicle-models' single-track model
(:mod:`behavior_id.core.models.single_track`): straight with the steering at zero, and lane changes
from one period of sinusoidal steering (10 s at 10 m/s, whose 5-95 % lateral transition spans about
60 m, as the paper reports). The bank is the paper's (constant velocity and the two sinusoidal
lane-change models) with its lane-change length fixed at 60 m. Measurements add white noise
``N(0, R)`` to the positions, or Brownian motion (a random walk whose steps are ``N(0, R)``),
as the paper's table describes.

Random numbers: run ``seed`` draws its standard normals from ``numpy.random.default_rng(seed)``;
the same draws, scaled by each case's R, serve every case and maneuver (common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.config.loading import build_from_file
from behavior_id.core.models import single_track
from behavior_id.core.scoring.detection import DEFAULT_THRESHOLD
from behavior_id.core.tracking.bank_recipes import maneuver_models
from behavior_id.runtime.atomic_io import write_text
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

NOISE_KINDS = ("white", "brownian")


@dataclass(frozen=True)
class Stage2Case:
    """One cell of the case table.

    Attributes:
        name: Case name used in the tables.
        Q: Filter process noise: ``q`` for ``q I`` or the 4 diagonal entries
            ``(x [m^2], vx [m^2/s^2], y [m^2], vy [m^2/s^2])``.
        R: Measurement noise (filter and measurements): ``r`` or the 2 diagonal entries [m^2].
        P0: Initial covariance: ``p`` or the 4 diagonal entries.
        noise: ``white`` (``N(0, R)`` per sample) or ``brownian`` (a random walk with
            ``N(0, R)`` steps).
        start: Where the bank's lane-change models begin [m]; default the study's.
    """

    name: str
    Q: float | tuple[float, ...]
    R: float | tuple[float, ...]
    P0: float | tuple[float, ...] = 100.0
    noise: str = "white"
    start: float | None = None

    def __post_init__(self) -> None:
        check_noise(self)
        if self.noise not in NOISE_KINDS:
            raise ValueError(f"noise must be one of {NOISE_KINDS}; got {self.noise!r}")
        if self.start is not None and not np.isfinite(self.start):
            raise ValueError(f"start must be finite; got {self.start!r}")


@dataclass(frozen=True)
class Stage2Study:
    """The experiment file ``experiments/paper_stage2.toml``.

    Attributes:
        study: Must be ``"paper_stage2"``.
        cases: The case table.
        description: Free text.
        dt: Sampling time [s].
        duration: Run length [s].
        speed: The vehicle's constant speed [m/s] (the filters start from it too).
        period: Steering period of the lane changes [s].
        lane_width: Lane width [m]: the lane change's lateral offset and the models'.
        length: The bank's lane-change length L [m] (fixed at 60 m, as in the paper).
        start: Where the bank's lane-change models begin [m]: 0, the steering's onset, is
            the paper's known onset; a case may override it.
        seeds: Monte Carlo runs per cell.
        threshold: Detection threshold on the true model's weight.
        maneuvers: Which maneuvers to simulate.
        weight_floor: Bank weight floor (0: classic MMAE).
        jacobian_form: ``"exact"`` or the paper's ``"printed"`` Jacobian.
        figure_cases: Cases that get a weights-against-time PNG per maneuver.
    """

    study: str
    cases: tuple[Stage2Case, ...]
    description: str = ""
    dt: float = 0.1
    duration: float = 15.0
    speed: float = 10.0
    period: float = 10.0
    lane_width: float = 3.7
    length: float = 60.0
    start: float = 0.0
    seeds: int = 100
    threshold: float = DEFAULT_THRESHOLD
    maneuvers: tuple[str, ...] = MANEUVERS
    weight_floor: float = 0.0
    jacobian_form: str = "exact"
    figure_cases: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.study != "paper_stage2":
            raise ValueError(f"study must be 'paper_stage2'; got {self.study!r}")
        for name in ("dt", "duration", "speed", "period", "lane_width", "length"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0; got {value!r}")
        if not np.isfinite(self.start):
            raise ValueError(f"start must be finite; got {self.start!r}")
        check_study(self)


def load(path: str | Path, data: dict) -> Stage2Study:
    """Build the study from a parsed experiment file, rejecting unknown keys."""
    return build_from_file(Stage2Study, path, data)


def models(study: Stage2Study, case: Stage2Case) -> list:
    """The bank's models: straight, and the lane changes over ``length`` from the start."""
    start = study.start if case.start is None else case.start
    return maneuver_models(study.lane_width, study.length, study.jacobian_form, start=start)


def run_cell(study: Stage2Study, case: Stage2Case, maneuver: str, seeds: int,
             make_bank: BankFactory | None = None
             ) -> tuple[np.ndarray, np.ndarray, pd.DataFrame]:
    """Every seed of one (case, maneuver) cell as one batched bank.

    ``make_bank`` builds the estimator from ``(models, dt, Q, R, x0, P0)``; default the
    study's MMAE bank.

    Returns:
        The sample times ``(T,)``, weight histories ``(seeds, T, 3)`` and one row per run.
    """
    Q, R, P0 = noise_matrices(case)
    truth = single_track.simulate(maneuver, study.speed, study.period, study.lane_width,
                                  study.duration, study.dt)
    steps = len(truth) - 1
    eps = np.stack([np.random.default_rng(seed).standard_normal((steps, 2))
                    for seed in range(seeds)]) @ np.linalg.cholesky(R).T
    if case.noise == "brownian":
        eps = np.cumsum(eps, axis=1)
    z = truth[None, 1:, [0, 2]] + eps
    bank_models = models(study, case)
    truth_index = [m.name for m in bank_models].index(maneuver)
    x0 = np.broadcast_to(truth[0], (seeds, 4))
    times = study.dt * np.arange(steps + 1)
    # a lane change ends with its steering input; straight driving with the run
    end = np.full(seeds, times[-1] if maneuver == "straight" else min(study.period, times[-1]))
    make = bank_factory(study, make_bank)
    weights, rows = identify(make(bank_models, study.dt, Q, R, x0, P0), z, times, truth_index,
                             end, study.threshold, np.broadcast_to(truth, (seeds, *truth.shape)))
    return times, weights, rows.assign(case=case.name, maneuver=maneuver)


def markdown(study: Stage2Study, summary: pd.DataFrame) -> str:
    """The case table: per maneuver, the share identified and the median detection time."""
    maneuvers = list(study.maneuvers)
    lines = ["| case | Q | R | noise | models from | "
             + " | ".join(f"{m}: identified %, median s" for m in maneuvers) + " |",
             "|---|---|---|---|---|" + "---|" * len(maneuvers)]
    by = summary.set_index(["case", "maneuver"])
    for case in study.cases:
        start = study.start if case.start is None else case.start
        cells = []
        for m in maneuvers:
            row = by.loc[(case.name, m)]
            median = "-" if np.isnan(row["median_s"]) else f"{row['median_s']:.1f}"
            cells.append(f"{row['identified_pct']:.0f}, {median}")
        q = case.Q if isinstance(case.Q, float | int) else "diag" + str(tuple(case.Q))
        lines.append(f"| {case.name} | {q} | {case.R} | {case.noise} | {start:g} m | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run(study: Stage2Study, out_dir: str | Path, *, seeds: int | None = None,
        progress: bool = True) -> pd.DataFrame:
    """Run the case table and write its tables and figures into ``out_dir``.

    Writes ``detection_times.csv``, ``summary.csv`` (the stage 1 columns), ``summary.md``,
    ``summary.png`` and, for each of ``figure_cases``, ``weights_<case>_<maneuver>.png``.
    """
    seeds = study.seeds if seeds is None else seeds

    def figure_title(case: Stage2Case, maneuver: str) -> str:
        start = study.start if case.start is None else case.start
        return (f"paper stage 2 (single-track truth), {case.name}: {maneuver}\n"
                f"Q={case.Q}, R={case.R}, {case.noise} noise, models from x = {start} m")

    summary = run_study(
        study, out_dir, seeds, progress, name="paper_stage2", run_cell=run_cell,
        model_names=lambda case: [m.name for m in models(study, case)],
        figure_title=figure_title,
        summary_title=f"paper stage 2: {seeds} runs per cell, threshold {study.threshold}")
    write_text(markdown(study, summary), Path(out_dir) / "summary.md")
    return summary
