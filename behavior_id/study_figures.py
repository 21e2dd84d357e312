"""Figures of the studies: weights against time (as the paper's figures 3-5), and summaries."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from behavior_id.atomic_io import write_with

COLORS = {"straight": "tab:blue", "left": "tab:green", "right": "tab:red"}


def plot_weights(times: np.ndarray, weights: np.ndarray, names: Sequence[str], title: str,
                 path: str | Path, *, marks: dict[str, float] | None = None) -> Path:
    """Plot one run's weights over time, with the median and 10-90 % band over all runs.

    Args:
        times: Sample times ``(T,)`` [s].
        weights: Weight histories ``(runs, T, M)``; run 0 is drawn as solid lines.
        names: Model names, one per weight column.
        title: Figure title.
        path: Destination PNG.
        marks: Vertical markers, label to time [s] (NaN markers are skipped).

    Returns:
        The destination path.
    """
    fig, ax = plt.subplots(figsize=(7.0, 3.6), layout="constrained")
    for j, name in enumerate(names):
        color = COLORS.get(name)
        lo, mid, hi = np.percentile(weights[:, :, j], [10, 50, 90], axis=0)
        ax.fill_between(times, lo, hi, color=color, alpha=0.15, linewidth=0)
        ax.plot(times, mid, color=color, linestyle="--", linewidth=1.0)
        ax.plot(times, weights[0, :, j], color=color, linewidth=1.8, label=name)
    for k, (label, t) in enumerate((marks or {}).items()):
        if np.isfinite(t):
            ax.axvline(t, color="0.3", linestyle=":" if k else "-.", linewidth=1.0)
            ax.annotate(label, (t, 1.02), xycoords=("data", "axes fraction"), fontsize=8,
                        ha="center")
    ax.set(xlabel="time [s]", ylabel="weight", ylim=(-0.02, 1.02), xlim=(times[0], times[-1]))
    ax.set_title(title, fontsize=9, pad=14)
    ax.legend(loc="center right", fontsize=8, title="solid: run 0, dashed: median\n"
              f"band: 10-90 % of {weights.shape[0]} runs", title_fontsize=7)
    ax.grid(alpha=0.3)
    out = write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=120))
    plt.close(fig)
    return out


def plot_summary(summary: pd.DataFrame, path: str | Path, title: str) -> Path:
    """Bar charts of the share identified and the median detection time, per case and maneuver.

    Args:
        summary: Table with columns ``case, maneuver, identified_pct, median_s, p10_s, p90_s``.
        path: Destination PNG.
        title: Figure title.

    Returns:
        The destination path.
    """
    cases = list(dict.fromkeys(summary["case"]))
    maneuvers = list(dict.fromkeys(summary["maneuver"]))
    table = summary.set_index(["case", "maneuver"])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9.0, 6.0), sharex=True,
                                      layout="constrained")
    width = 0.8 / len(maneuvers)
    x = np.arange(len(cases))
    for k, maneuver in enumerate(maneuvers):
        rows = table.xs(maneuver, level="maneuver").reindex(cases)
        offset = x + (k - (len(maneuvers) - 1) / 2) * width
        color = COLORS.get(maneuver)
        top.bar(offset, rows["identified_pct"], width, color=color, label=maneuver)
        err = np.vstack([rows["median_s"] - rows["p10_s"], rows["p90_s"] - rows["median_s"]])
        bottom.bar(offset, rows["median_s"], width, color=color, yerr=err, capsize=2,
                   error_kw={"linewidth": 0.8})
    top.set(ylabel="identified [%]", ylim=(0, 105))
    top.legend(ncols=len(maneuvers), fontsize=8, loc="lower left")
    bottom.set(ylabel="detection time [s]\nmedian, 10-90 %")
    bottom.set_xticks(x, cases, rotation=30, ha="right", fontsize=8)
    for ax in (top, bottom):
        ax.grid(axis="y", alpha=0.3)
    top.set_title(title, fontsize=9)
    out = write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=120))
    plt.close(fig)
    return out
