"""Why right lane changes seemed to settle later than left ones: the paper's open question.

The paper (stage 1, Q = 0.1, R = 0.0025) saw the right lane change switch "a little longer before
settling down" and left the cause uninvestigated. This study reruns stage 1's left and right
lane changes over a grid of the suspects, on the same seeds:

* ``jacobian``: the exact derivative, the paper's printed entries (eqs 12-13) with the left
  model's phase shift by pi applied to them too, and the printed entries of the right model
  reused for the left one (``printed_unshifted``: the phase shift in the motion equation only);
* ``draws``: the same standard-normal draws for both maneuvers (``common``, as stage 1 does) or
  the left run's draws mirrored for the right one (``mirrored``: y and vy negated, which for the
  diagonal Q and R here makes the right run the exact mirror image of the left one);
* ``dt``: the sampling time (the discretisation).

The phase convention itself is checked by the tests: ``cos(pi dx / L - pi)``, the paper's left
model, gives exactly the mirror of the right model's ``vy``.

Per grid cell, ``asymmetry.csv`` has each direction's share identified and median detection
time, the paired difference right minus left per seed (mean and Student-t 95 % interval over
the seeds where both were identified), and the largest difference between the left run's
weights and the right run's mirrored weights (0 when the two runs are mirror images).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats
from tqdm import tqdm

from behavior_id.config.loading import build_from_file
from behavior_id.core.models.lane_change import JACOBIANS
from behavior_id.runtime.atomic_io import write_csv, write_text
from behavior_id.studies.synthetic.paper_stage1 import NoiseCase, Stage1Study, run_cell

DRAWS = ("common", "mirrored")
COLUMNS = ["case", "jacobian", "draws", "dt", "left_identified_pct", "right_identified_pct",
           "left_median_s", "right_median_s", "paired_runs", "right_minus_left_mean_s",
           "right_minus_left_low_s", "right_minus_left_high_s", "max_mirror_weight_error"]


@dataclass(frozen=True)
class AsymmetryStudy:
    """The experiment file ``experiments/asymmetry.toml``.

    Attributes:
        study: Must be ``"asymmetry"``.
        cases: Noise cases (stage 1's).
        jacobians: Jacobian forms to compare.
        draws: ``common`` and/or ``mirrored``.
        dts: Sampling times [s].
        description: Free text.
        duration: Run length [s] (as in stage 1).
        lane_width: Lane width [m].
        length: The lane change's length L [m].
        x0: Initial true state ``(x, vx, y, vy)`` [m, m/s].
        seeds: Runs per cell.
        threshold: Detection threshold.
    """

    study: str
    cases: tuple[NoiseCase, ...]
    jacobians: tuple[str, ...] = JACOBIANS
    draws: tuple[str, ...] = DRAWS
    dts: tuple[float, ...] = (0.1,)
    description: str = ""
    duration: float = 15.0
    lane_width: float = 3.7
    length: float = 150.0
    x0: tuple[float, ...] = (0.0, 10.0, 0.0, 0.0)
    seeds: int = 100
    threshold: float = 0.9

    def __post_init__(self) -> None:
        if self.study != "asymmetry":
            raise ValueError(f"study must be 'asymmetry'; got {self.study!r}")
        for name, allowed in (("jacobians", JACOBIANS), ("draws", DRAWS)):
            for value in getattr(self, name):
                if value not in allowed:
                    raise ValueError(f"{name}: unknown {value!r} (known: {', '.join(allowed)})")
        for dt in self.dts:
            if not (np.isfinite(dt) and dt > 0):
                raise ValueError(f"dts must be > 0; got {dt!r}")
        self.stage1(self.jacobians[0], self.draws[0], self.dts[0])  # validates the rest

    def stage1(self, jacobian: str, draws: str, dt: float) -> Stage1Study:
        """The stage 1 study of one grid cell."""
        return Stage1Study(study="paper_stage1", cases=self.cases, dt=dt,
                           duration=self.duration, lane_width=self.lane_width,
                           length=self.length, x0=self.x0, seeds=self.seeds,
                           threshold=self.threshold, maneuvers=("left", "right"),
                           jacobian_form=jacobian, mirrored_draws=draws == "mirrored",
                           figure_cases=())


def load(path: str | Path, data: dict) -> AsymmetryStudy:
    """Build the study from a parsed experiment file, rejecting unknown keys."""
    return build_from_file(AsymmetryStudy, path, data)


def cell(study: Stage1Study, case: NoiseCase, seeds: int) -> dict[str, float]:
    """Left against right for one case of one stage 1 variant."""
    _, w_left, left = run_cell(study, case, "left", seeds)
    _, w_right, right = run_cell(study, case, "right", seeds)
    # mirror: the right run's (straight, left, right) weights read as (straight, right, left)
    error = float(np.max(np.abs(w_left - w_right[..., [0, 2, 1]])))
    both = left["detected"].to_numpy() & right["detected"].to_numpy()
    diff = (right["detection_s"].to_numpy() - left["detection_s"].to_numpy())[both]
    if len(diff) >= 2 and np.ptp(diff) > 0:
        low, high = stats.t.interval(0.95, len(diff) - 1, loc=diff.mean(),
                                     scale=stats.sem(diff))
    else:
        low = high = float(diff.mean()) if len(diff) else np.nan
    return {"left_identified_pct": 100.0 * left["detected"].mean(),
            "right_identified_pct": 100.0 * right["detected"].mean(),
            "left_median_s": float(left.loc[left["detected"], "detection_s"].median()),
            "right_median_s": float(right.loc[right["detected"], "detection_s"].median()),
            "paired_runs": int(both.sum()),
            "right_minus_left_mean_s": float(diff.mean()) if len(diff) else np.nan,
            "right_minus_left_low_s": float(low), "right_minus_left_high_s": float(high),
            "max_mirror_weight_error": error}


def markdown(table: pd.DataFrame) -> str:
    """The table as Markdown."""
    lines = ["| case | Jacobian | draws | dt s | identified % L / R | median s L / R | "
             "right - left s [95 % CI] | max mirror error |", "|---|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        lines.append(
            f"| {r.case} | {r.jacobian} | {r.draws} | {r.dt:g} | "
            f"{r.left_identified_pct:.0f} / {r.right_identified_pct:.0f} | "
            f"{r.left_median_s:.2f} / {r.right_median_s:.2f} | "
            f"{r.right_minus_left_mean_s:+.3f} [{r.right_minus_left_low_s:+.3f}, "
            f"{r.right_minus_left_high_s:+.3f}] | {r.max_mirror_weight_error:.1e} |")
    return "\n".join(lines) + "\n"


def run(study: AsymmetryStudy, out_dir: str | Path, *, seeds: int | None = None,
        progress: bool = True) -> pd.DataFrame:
    """Run the grid and write ``asymmetry.csv`` and ``asymmetry.md`` into ``out_dir``."""
    seeds = study.seeds if seeds is None else seeds
    grid = [(case, j, d, dt) for case in study.cases for j in study.jacobians
            for d in study.draws for dt in study.dts]
    rows = []
    for case, jacobian, draws, dt in tqdm(grid, desc="asymmetry", unit="cell",
                                          disable=not progress):
        stage1 = study.stage1(jacobian, draws, dt)
        rows.append({"case": case.name, "jacobian": jacobian, "draws": draws, "dt": dt,
                     **cell(stage1, case, seeds)})
    table = pd.DataFrame(rows, columns=COLUMNS)
    out = Path(out_dir)
    write_csv(table, out / "asymmetry.csv")
    write_text(markdown(table), out / "asymmetry.md")
    return table
