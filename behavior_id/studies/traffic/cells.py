"""The episode cells of a traffic scenario run, in this process or on local workers.

A traffic run (:func:`behavior_id.studies.traffic.run`, ``behavior-id run SCENARIO``) records
one episode per seed and lane-change setting, then runs every bank variant on it at each noise
level. :func:`identified` gives those cells, ``(episode, noise index, risk recorder,
estimates)``, in the order of the seeds, then the noise levels:

* with one worker, in this process: every seed recorded in one highway-env environment, then
  cell after cell identified (the run as it always was);
* with more (``behavior-id run SCENARIO --workers N``), each seed is recorded and identified
  in a worker process of :func:`behavior_id.runtime.cell_pool.local_pool`, and the cells
  come back in the same order, whichever worker finished first.

Every episode is reset from its own seed and every noise level draws its measurements from
``numpy.random.default_rng([seed, noise index])``, so the cells, and the tables built from
them, are the same bytes with any number of workers (``tests/test_traffic_cells.py``). Ctrl-C
stops the workers at once (nothing of the run is kept: its tables are written at the end).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pandas as pd

from behavior_id.config.scenario import LaneChangeSetting, Scenario
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape
from behavior_id.runtime.cell_pool import local_pool, progress_bar
from behavior_id.studies.traffic.identification import identify
from behavior_id.studies.traffic.risk import RiskRecorder
from behavior_id.studies.traffic.simulation import Episode, record

#: One cell: the episode, the noise level's index, the risk recorder (``None`` without an
#: ego) and each bank variant's estimates.
Cell = tuple[Episode, int, RiskRecorder | None, dict[str, pd.DataFrame]]


def identify_cell(scenario: Scenario, episode: Episode, k: int, shape: LaneChangeShape
                  ) -> tuple[RiskRecorder | None, dict[str, pd.DataFrame]]:
    """Every bank variant on one episode at noise level ``k``, the ego's risk recorded.

    Args:
        scenario: The scenario.
        episode: The recorded episode.
        k: Index of the noise level in ``scenario.noise``.
        shape: The setting's calibrated lane-change shape.

    Returns:
        The risk recorder (``None`` for traffic without an ego, SUMO's) and the estimates
        per variant (:func:`behavior_id.studies.traffic.identification.identify`).
    """
    seed, rows, ego, lanes = episode
    risk = (RiskRecorder(ego, rows, lanes, shape, scenario.risk, scenario.dt)
            if ego is not None else None)
    estimates = identify(scenario.bank, rows, lanes, scenario.dt, scenario.noise[k].model(),
                         np.random.default_rng([seed, k]), shape, observer=risk)
    return risk, estimates


def _seed_cells(scenario: Scenario, setting: LaneChangeSetting, seed: int,
                shape: LaneChangeShape) -> list[Cell]:
    """A worker's job: record one seed, identify it at every noise level."""
    (episode,) = record(scenario, setting, [seed], False)
    return [(episode, k, *identify_cell(scenario, episode, k, shape))
            for k in range(len(scenario.noise))]


def identified(scenario: Scenario, setting: LaneChangeSetting, seeds: int,
               shape: LaneChangeShape, workers: int = 1, progress: bool = True
               ) -> Iterator[Cell]:
    """The cells of one lane-change setting, seeds ``0 .. seeds - 1``, in order.

    Args:
        scenario: The scenario.
        setting: The lane-change setting.
        seeds: Number of seeds.
        shape: The setting's calibrated lane-change shape.
        workers: Local worker processes; 1 runs in this process.
        progress: Show a progress bar.

    Yields:
        ``(episode, k, risk, estimates)`` per seed, then per noise level ``k``.

    Raises:
        ValueError: If ``workers`` < 1.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1; got {workers!r}")
    label = f"{scenario.scenario}/{setting.name}"
    if workers == 1 or seeds == 1:
        recordings = record(scenario, setting, list(range(seeds)), progress)
        cells = [(rec, k) for rec in recordings for k in range(len(scenario.noise))]
        with progress_bar(iterable=cells, desc=f"{label} identify", unit="cell",
                          disable=not progress) as bar:
            for episode, k in bar:
                yield (episode, k, *identify_cell(scenario, episode, k, shape))
        return
    # the bar is closed (its line ended) whatever stops the loop
    with (local_pool(min(workers, seeds)) as pool,
          progress_bar(total=seeds, desc=f"{label} simulate and identify", unit="episode",
                       disable=not progress) as bar):
        futures = [pool.submit(_seed_cells, scenario, setting, seed, shape)
                   for seed in range(seeds)]
        for future in futures:
            cells = future.result()
            bar.update()
            yield from cells
