"""Benchmark: the speed-up of a sweep from 1 to 2 local workers, and its memory.

The same cells (episodes of the MMAE planner on ``scenarios/cut_in_avoidable.toml``, whose
bank needs no calibration) run on the local pool with one worker (in this process) and with
two worker processes, in the same run, each into a fresh store so nothing is reused.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import pandas as pd

from behavior_id.config.loading import ConfigError
from behavior_id.runtime.atomic_io import write_csv
from behavior_id.runtime.cell_pool import run_cells
from behavior_id.runtime.peak_memory import peak_rss_mib

SCENARIO = Path("scenarios/cut_in_avoidable.toml")
#: Episode length of the timed cells [s].
DURATION = 4.0


def _cells(n: int) -> list:
    from behavior_id.studies import sweep

    if not SCENARIO.is_file():
        raise ConfigError(f"{SCENARIO}: no such file (run the benchmark from the repository "
                          "root)")
    study = sweep.SweepStudy(study="sweep", scenarios=(str(SCENARIO),), policies=("mmae",),
                             seeds=n, duration=DURATION)
    with tempfile.TemporaryDirectory() as tmp:
        return sweep.cells(study, Path(tmp), progress=False)


def time_sweep(n: int, workers: int) -> float:
    """Seconds to run ``n`` cells with ``workers`` local workers, from an empty store."""
    from behavior_id.studies import sweep

    grid = _cells(n)
    with tempfile.TemporaryDirectory() as store:
        start = time.perf_counter()
        run_cells(sweep.run_cell, grid, [str(i) for i in range(n)], store, workers=workers,
                  progress=False)
        return time.perf_counter() - start


def run_sweep_benchmark(n: int, out_dir: str | Path) -> pd.DataFrame:
    """Time ``n`` cells with 1 and with 2 workers; write ``sweep_speedup.csv``.

    Returns:
        One row per worker count: seconds, cells per second, the speed-up over one worker, the
        peak resident memory of the sweep's own process and of its largest worker [MiB]
        (each measured in a fresh process).
    """
    time_sweep(1, 1)  # compile the kernels outside the timing
    seconds = {workers: time_sweep(n, workers) for workers in (1, 2)}
    rows = [{"cells": n, "workers": workers, "seconds": t, "cells_per_s": n / t,
             "speedup": seconds[1] / t,
             **dict(zip(("peak_rss_mib", "worker_peak_rss_mib"),
                        peak_rss_mib(time_sweep, n, workers, children=True), strict=True))}
            for workers, t in seconds.items()]
    from behavior_id.benchmarks.sumo import cpu_model  # the machine, beside every figure

    table = pd.DataFrame(rows).assign(cpu=cpu_model(), cores=os.cpu_count())
    write_csv(table.round(4), Path(out_dir) / "sweep_speedup.csv")
    return table
