"""Parameter sweeps of the planner study (``behavior-id sweep experiments/FILE.toml``).

An experiment file with ``study = "sweep"`` declares a grid: scenario files, their lane-change
settings and noise levels (by name), bank parameters (each a list of values; the lists are
crossed), policies (:data:`behavior_id.studies.planning.POLICIES`) and seeds. Each cell of the
grid is one episode of :func:`behavior_id.studies.planning.run_episode`.

Cells run on a local process pool or on a Dask cluster (:mod:`behavior_id.runtime.cell_pool`), each
kept as it finishes, so a killed sweep resumes where it stopped. The tables are built from the
rows in grid order, so the same grid gives byte-identical CSV wherever it ran:

* ``cells.csv``: one row per episode, tagged with its scenario, setting, noise level, bank
  parameters (``bank.<name>`` columns), policy and seed;
* ``summary.csv``: per scenario, setting, noise level, bank point and policy, the crash rate
  with its Wilson 95 % interval, mean speed and lane changes per episode with Student-t 95 %
  intervals (as ``behavior-id plan``);
* ``sweep.png``: the crash rates with their intervals.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from behavior_id.config.loading import ConfigError, build, build_from_file, load_toml
from behavior_id.core.tracking.maneuver_bank import ManeuverBankConfig
from behavior_id.reporting.policy_figures import plot_sweep
from behavior_id.runtime.atomic_io import write_csv
from behavior_id.runtime.cell_pool import cell_key, run_cells
from behavior_id.studies import planning, traffic

#: Columns of ``cells.csv`` before the bank parameters.
KEY_COLUMNS = ["scenario", "setting", "noise"]


@dataclass(frozen=True)
class SweepStudy:
    """An experiment file with ``study = "sweep"``.

    Attributes:
        study: Must be ``"sweep"``.
        scenarios: Scenario files (relative to the experiment file's folder).
        policies: Policies to run (of :data:`~behavior_id.studies.planning.POLICIES`).
        seeds: Episodes per cell (seeds ``0 .. seeds - 1``).
        settings: Lane-change setting names; empty: each scenario's first.
        noise: Noise level names; empty: each scenario's first.
        bank: Bank parameters to sweep: ``name = [value, ...]`` for fields of
            :class:`~behavior_id.core.tracking.maneuver_bank.ManeuverBankConfig`, crossed with each
            other; they replace the scenario's own values.
        duration: Episode length [s]; absent: each scenario's own.
        workers: Local worker processes (the command line's ``--workers`` wins).
        calibrations: Folder (relative to the experiment file's folder) of the scenarios'
            ``<scenario>/calibration.csv`` (``behavior-id calibrate``), made there if missing;
            empty: inside the sweep's output folder.
        description: Free text.
    """

    study: str
    scenarios: tuple[str, ...]
    policies: tuple[str, ...] = ("mmae", "constant_velocity")
    seeds: int = 10
    settings: tuple[str, ...] = ()
    noise: tuple[str, ...] = ()
    bank: dict[str, Any] = field(default_factory=dict)
    duration: float | None = None
    workers: int = 1
    calibrations: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if self.study != "sweep":
            raise ValueError(f"study must be 'sweep'; got {self.study!r}")
        if not self.scenarios:
            raise ValueError("scenarios must name at least one scenario file")
        unknown = [p for p in self.policies if p not in planning.POLICIES]
        if not self.policies or unknown:
            raise ValueError(f"policies must be some of {planning.POLICIES}; got "
                             f"{list(self.policies)!r}")
        if self.seeds < 1 or self.workers < 1:
            raise ValueError(f"seeds and workers must be >= 1; got {self.seeds!r}, "
                             f"{self.workers!r}")
        if self.duration is not None and not self.duration > 0:
            raise ValueError(f"duration must be > 0; got {self.duration!r}")
        for name, values in self.bank.items():
            if not isinstance(values, list | tuple) or not values:
                raise ValueError(f"bank.{name} must be a non-empty list of values to sweep; "
                                 f"got {values!r}")
        for point in self.bank_points():
            build(ManeuverBankConfig, point, "bank")  # names and values, checked now

    def bank_points(self) -> list[dict[str, Any]]:
        """Every combination of the bank parameters, the first varying slowest."""
        names = list(self.bank)
        return [dict(zip(names, combo, strict=True))
                for combo in itertools.product(*(self.bank[n] for n in names))]


def load(path: str | Path, data: dict) -> SweepStudy:
    """Build the study from a parsed experiment file, rejecting unknown keys."""
    study = build_from_file(SweepStudy, path, data)
    base = Path(path).parent
    return dataclasses.replace(study, scenarios=tuple(str(base / s) for s in study.scenarios),
                               calibrations=str(base / study.calibrations)
                               if study.calibrations else "")


@dataclass(frozen=True)
class SweepCell:
    """One cell of the grid: its tags and the episode to run."""

    tags: tuple[tuple[str, Any], ...]
    episode: planning.PlanCell


def run_cell(cell: SweepCell) -> dict[str, Any]:
    """Run one cell (on any worker): its row of ``cells.csv``."""
    return {**dict(cell.tags), **planning.run_episode(cell.episode)}


def _tag(value: Any) -> Any:
    """A bank value as a table cell: lists as JSON text."""
    return json.dumps(list(value)) if isinstance(value, list | tuple) else value


def cells(study: SweepStudy, out: Path, progress: bool) -> list[SweepCell]:
    """The grid in order: scenario, setting, noise, bank point, policy, seed.

    Raises:
        ConfigError: If a scenario file is bad or a setting or noise name is not in it.
    """
    # each bank point as the config's own types (lists become tuples), once for all scenarios
    points = [(point, build(ManeuverBankConfig, point, "bank")) for point in study.bank_points()]
    grid = []
    for path in study.scenarios:
        scenario = traffic.load(path, load_toml(path))
        # the lane-change shapes are calibrated on the scenario's own episodes, whatever
        # duration the sweep's cells run for (short cells hold too few lane changes)
        folder = Path(study.calibrations) if study.calibrations else out / "calibration"
        shape = traffic.shapes(scenario, folder / scenario.scenario, progress)
        if study.duration is not None:
            scenario = dataclasses.replace(scenario, duration=study.duration)
        names = [s.name for s in scenario.lane_change]
        levels = [n.name for n in scenario.noise]
        for wanted, known, group in ((study.settings, names, "setting"),
                                     (study.noise, levels, "noise level")):
            missing = [w for w in wanted if w not in known]
            if missing:
                raise ConfigError(f"{path}: no {group} {missing[0]!r} (known: {known})")
        variants = []  # the scenario at each bank point, with the point's tags
        for point, coerced in points:
            try:
                bank = dataclasses.replace(scenario.bank,
                                           **{k: getattr(coerced, k) for k in point})
            except ValueError as error:
                raise ConfigError(f"{path}: bank {point}: {error}") from error
            variants.append((dataclasses.replace(scenario, bank=bank),
                             tuple((f"bank.{k}", _tag(v)) for k, v in point.items())))
        for setting in study.settings or names[:1]:
            for noise in study.noise or levels[:1]:
                for at, bank_tags in variants:
                    tags = (("scenario", scenario.scenario), ("setting", setting),
                            ("noise", noise), *bank_tags)
                    for policy in study.policies:
                        for seed in range(study.seeds):
                            grid.append(SweepCell(tags, planning.PlanCell(
                                at, names.index(setting), levels.index(noise), shape[setting],
                                policy, seed)))
    return grid


def summarize(table: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Per cell of ``keys`` and policy, :func:`behavior_id.studies.planning.summarize`."""
    parts = []
    for key, group in table.groupby(keys, sort=False, dropna=False):
        stats = planning.summarize(group.drop(columns=keys))
        for name, value in zip(keys, key, strict=True):
            stats.insert(keys.index(name), name, value)
        parts.append(stats)
    return pd.concat(parts, ignore_index=True)


def run(study: SweepStudy, out_dir: str | Path, *, seeds: int | None = None,
        workers: int | None = None, scheduler: str | None = None,
        progress: bool = True) -> pd.DataFrame:
    """Run the sweep and write ``cells.csv``, ``summary.csv`` and ``sweep.png``.

    Args:
        study: The sweep.
        out_dir: Output folder; finished cells are kept in ``<out_dir>/.sweep_cells/``.
        seeds: Override of the episodes per cell.
        workers: Local worker processes (default the file's ``workers``).
        scheduler: A Dask scheduler address, ``tcp://HOST:PORT``; absent: the local pool.
        progress: Show a progress bar with cells done and the ETA.

    Returns:
        The summary table.
    """
    if seeds is not None:
        study = dataclasses.replace(study, seeds=seeds)
    out = Path(out_dir)
    grid = cells(study, out, progress)
    rows = run_cells(run_cell, grid, [cell_key(cell) for cell in grid], out / ".sweep_cells",
                     workers=workers or study.workers, scheduler=scheduler,
                     desc=f"sweep {out.name}", progress=progress)
    table = pd.DataFrame(rows)
    keys = KEY_COLUMNS + [f"bank.{k}" for k in study.bank]
    table = table[keys + planning.EPISODE_COLUMNS]
    write_csv(table, out / "cells.csv")
    summary = summarize(table, keys)
    write_csv(summary, out / "summary.csv")
    plot_sweep(summary, keys, out / "sweep.png",
         f"{out.name}: {study.seeds} episodes per cell and policy")
    return summary
