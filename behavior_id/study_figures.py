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
    runs = weights.shape[0]
    for j, name in enumerate(names):
        color = COLORS.get(name)
        if runs > 1:
            lo, mid, hi = np.percentile(weights[:, :, j], [10, 50, 90], axis=0)
            ax.fill_between(times, lo, hi, color=color, alpha=0.15, linewidth=0)
            ax.plot(times, mid, color=color, linestyle="--", linewidth=1.0)
        ax.plot(times, weights[0, :, j], color=color, linewidth=1.8, label=name)
    shown = [(label, t) for label, t in (marks or {}).items() if np.isfinite(t)]
    for k, (label, t) in enumerate(shown):
        ax.axvline(t, color="0.3", linestyle=":" if k else "-.", linewidth=1.0)
        # alternate heights, so that marks close in time stay readable
        ax.annotate(label, (t, 1.02 + 0.07 * (k % 2)), xycoords=("data", "axes fraction"),
                    fontsize=8, ha="center")
    ax.set(xlabel="time [s]", ylabel="weight", ylim=(-0.02, 1.02), xlim=(times[0], times[-1]))
    ax.set_title(title, fontsize=9, pad=30)
    ax.legend(loc="center right", fontsize=8,
              title=(f"solid: run 0, dashed: median\nband: 10-90 % of {runs} runs"
                     if runs > 1 else None), title_fontsize=7)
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


def plot_traffic(out_dir: str | Path, title: str, variant: str) -> list[Path]:
    """Figures of a traffic run, from its CSV files.

    ``lane_change_weights.png``: the weights of ``variant`` (the bank in ``tracks.csv``) for
    the longest-tracked completed lane change of the last lane-change setting in
    ``tracks.csv``, with the true onset, boundary crossing, end and detection marked.
    ``variants.png``: share identified before the crossing, median latency and false alarms of
    each bank variant, per lane-change setting and noise level.

    Returns:
        The paths written.
    """
    out = Path(out_dir)
    written = []
    summary = pd.read_csv(out / "summary.csv")
    events = pd.read_csv(out / "events.csv")
    tracks_path = out / "tracks.csv"
    if tracks_path.is_file():
        tracks = pd.read_csv(tracks_path)
        first = tracks.iloc[-1]
        tracks = tracks[tracks["noise"] == tracks["noise"].iloc[0]]
        first = first.copy()
        first["noise"] = tracks["noise"].iloc[0]
        done = events[(events["variant"] == variant) & (events["seed"] == first["seed"])
                      & (events["setting"] == first["setting"])
                      & (events["noise"] == first["noise"])
                      & events["crossing_s"].notna()]
        if len(done):
            event = done.sort_values("tracked_s", ascending=False).iloc[0]
            rows = tracks[(tracks["vehicle_id"] == event["vehicle_id"])
                          & (tracks["setting"] == first["setting"])
                          & (tracks["noise"] == first["noise"])
                          & (tracks["t_s"].between(event["onset_s"] - 4, event["end_s"] + 4))]
            weights = rows[["p_straight", "p_left", "p_right"]].to_numpy()[None]
            written.append(plot_weights(
                rows["t_s"].to_numpy(), weights, ["straight", "left", "right"],
                f"{title}\n{variant} bank: vehicle {int(event['vehicle_id'])}, "
                f"{event['maneuver']} lane change ({first['setting']}, {first['noise']}, "
                f"seed {int(first['seed'])})",
                out / "lane_change_weights.png",
                marks={"onset": event["onset_s"], "crossing": event["crossing_s"],
                       "end": event["end_s"], "detected": event["detected_s"]}))
    rows = summary[summary["maneuver"] == "all"]
    cells = list(dict.fromkeys(zip(rows["setting"], rows["noise"], strict=True)))
    variants = list(dict.fromkeys(rows["variant"]))
    fig, axes = plt.subplots(3, 1, figsize=(9.0, 7.5), sharex=True, layout="constrained")
    x = np.arange(len(cells))
    width = 0.8 / len(variants)
    for k, variant in enumerate(variants):
        sel = rows[rows["variant"] == variant].set_index(["setting", "noise"]).reindex(cells)
        offset = x + (k - (len(variants) - 1) / 2) * width
        for ax, column in zip(axes, ("before_crossing_pct", "median_latency_s",
                                     "false_alarms_per_vehicle_min"), strict=True):
            ax.bar(offset, sel[column], width, label=variant)
    for ax, label in zip(axes, ("identified before\ncrossing [%]", "median latency [s]",
                                "false alarms\n[per vehicle-min]"), strict=True):
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 105)
    axes[0].legend(fontsize=8, ncols=len(variants), loc="lower center",
                   bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.suptitle(title, fontsize=9)
    axes[-1].set_xticks(x, [f"{s}\n{n}" for s, n in cells], fontsize=8)
    written.append(write_with(out / "variants.png",
                              lambda tmp: fig.savefig(tmp, format="png", dpi=120)))
    plt.close(fig)
    return written
