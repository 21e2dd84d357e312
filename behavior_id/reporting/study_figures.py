"""Figures of the studies: weights against time (as the paper's figures 3-5), and summaries."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from behavior_id.runtime.atomic_io import write_with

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
    each bank variant, per lane-change setting and noise level. ``latency_histograms.png``
    (:func:`plot_latency_histograms`) and, with a risk map, ``risk_timeline.png``
    (:func:`plot_risk_timeline`).

    Returns:
        The paths written.
    """
    out = Path(out_dir)
    written = []
    summary = pd.read_csv(out / "summary.csv")
    events = pd.read_csv(out / "events.csv")
    if "truth" in summary.columns:  # the figures show the simulator's intent
        summary = summary[summary["truth"] == "intent"]
        events = events[events["truth"] == "intent"]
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
    if len(events):
        written.append(plot_latency_histograms(events, variant, out / "latency_histograms.png",
                                               title))
    risk_map_path, risk_events_path = out / "risk_map.csv", out / "risk_events.csv"
    if risk_map_path.is_file() and risk_events_path.is_file():
        risk_map = pd.read_csv(risk_map_path, keep_default_na=False)
        if len(risk_map):
            written.append(plot_risk_timeline(
                risk_map, pd.read_csv(risk_events_path, keep_default_na=False),
                out / "risk_timeline.png", title))
    return written


def plot_replay(out_dir: str | Path, tracks: pd.DataFrame, events: pd.DataFrame,
                detections: pd.DataFrame, variant: str, title: str) -> list[Path]:
    """Figures of a replay (:mod:`behavior_id.studies.traffic.replay`).

    ``lane_change_weights.png``: the estimated lateral position and the weights of
    ``variant`` for the longest-tracked lane change, with its onset, crossing, end and
    detection marked (nothing when the recording has no lane change).
    ``latency_histograms.png`` (:func:`plot_latency_histograms`), when it has one.

    Args:
        out_dir: Output folder.
        tracks: The replay's ``tracks.csv`` table.
        events: Its ``events.csv`` table.
        detections: Its detections (:data:`~.traffic.scoring.DETECTION_COLUMNS`, with
            ``road``, ``variant``, ``noise`` and ``setting``).
        variant: The variant to show.
        title: Figure title.

    Returns:
        The paths written.
    """
    out = Path(out_dir)
    mine = detections[detections["variant"] == variant]
    if not len(mine):
        return []
    event = mine.assign(span=mine["end_s"] - mine["onset_s"]).sort_values(
        ["tracked_s", "span"], ascending=False).iloc[0]
    rows = tracks[(tracks["variant"] == variant) & (tracks["road"] == event["road"])
                  & (tracks["track_id"] == event["vehicle_id"])
                  & tracks["t"].between(event["onset_s"] - 4, event["end_s"] + 4)]
    times = rows["t"].to_numpy()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 5.0), sharex=True,
                                      layout="constrained")
    top.plot(times, rows["y"], color="0.2", linewidth=1.5)
    top.set(ylabel="estimated y [m]")
    top.grid(alpha=0.3)
    for name in ("straight", "left", "right"):
        bottom.plot(times, rows[f"p_{name}"], color=COLORS[name], linewidth=1.8, label=name)
    marks = {"onset": event["onset_s"], "crossing": event["crossing_s"],
             "end": event["end_s"], "detected": event["detected_s"]}
    for k, (label, time) in enumerate(m for m in marks.items() if np.isfinite(m[1])):
        for ax in (top, bottom):
            ax.axvline(time, color="0.3", linestyle=":" if k else "-.", linewidth=1.0)
        top.annotate(label, (time, 1.02 + 0.08 * (k % 2)), xycoords=("data", "axes fraction"),
                     fontsize=8, ha="center")
    bottom.set(xlabel="time [s]", ylabel="weight", ylim=(-0.02, 1.02))
    bottom.legend(fontsize=8, loc="center left")
    bottom.grid(alpha=0.3)
    fig.suptitle(f"{title}\n{variant} bank: track {event['vehicle_id']} ({event['road']}), "
                 f"{event['maneuver']} lane change", fontsize=9)
    written = [write_with(out / "lane_change_weights.png",
                          lambda tmp: fig.savefig(tmp, format="png", dpi=110))]
    plt.close(fig)
    written.append(plot_latency_histograms(detections, variant, out / "latency_histograms.png",
                                           title))
    return written


def plot_latency_histograms(events: pd.DataFrame, variant: str, path: Path, title: str
                            ) -> Path:
    """Detection latency of ``variant`` per maneuver (columns) and noise level (rows).

    One histogram per lane-change setting in each panel; events never identified are counted
    in the panel's title.
    """
    events = events[events["variant"] == variant]
    noises = list(dict.fromkeys(events["noise"]))
    maneuvers = [m for m in ("left", "right") if m in set(events["maneuver"])]
    settings = list(dict.fromkeys(events["setting"]))
    fig, axes = plt.subplots(len(noises), len(maneuvers), squeeze=False, sharex=True,
                             figsize=(4.2 * len(maneuvers), 1.9 * len(noises) + 0.8),
                             layout="constrained")
    top = max(1.0, float(np.nanmax(events["latency_s"], initial=1.0)))
    bins = np.linspace(0.0, top, 25)
    for (i, noise), (j, maneuver) in ((a, b) for a in enumerate(noises)
                                      for b in enumerate(maneuvers)):
        ax = axes[i, j]
        cell = events[(events["noise"] == noise) & (events["maneuver"] == maneuver)]
        for setting in settings:
            latency = cell.loc[cell["setting"] == setting, "latency_s"]
            ax.hist(latency.dropna(), bins=bins, alpha=0.6, label=setting)
        ax.set_title(f"{maneuver}, {noise}: {len(cell)} events, "
                     f"{int(cell['latency_s'].isna().sum())} not identified", fontsize=8)
        ax.tick_params(labelsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("latency from onset [s]", fontsize=8)
    axes[0, 0].legend(fontsize=7, title="lane changes", title_fontsize=7)
    fig.suptitle(f"{title}\n{variant} bank: detection latency", fontsize=9)
    out = write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
    return out


HORIZON_COLORS = {"near_term": "tab:red", "long_horizon": "gold"}


def plot_risk_timeline(risk_map: pd.DataFrame, risk_events: pd.DataFrame, path: Path,
                       title: str) -> Path:
    """The ego's risk against time, for the first episode of ``risk_map.csv``.

    Top: each candidate maneuver's worst probability of collision over the horizon, the ego's
    current maneuver drawn thick. Bottom: the risk events of that episode, one row per other
    vehicle, coloured by horizon class and hatched when unexpected.
    """
    first = risk_map.iloc[0]
    keys = ["setting", "noise", "seed"]
    episode = risk_map[(risk_map[keys] == first[keys]).all(axis=1)]
    actions = [c.removeprefix("p_") for c in episode.columns if c.startswith("p_")]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9.0, 5.2), sharex=True,
                                      height_ratios=[3, 2], layout="constrained")
    t = episode["t_s"].to_numpy()
    for action in actions:
        current = (episode["ego_action"] == action).to_numpy()
        line, = top.plot(t, episode[f"p_{action}"], lw=1.0, label=action)
        top.plot(t, np.where(current, episode[f"p_{action}"], np.nan), lw=3.5,
                 color=line.get_color())
    top.set_ylabel("worst probability of\ncollision over the horizon")
    top.set_ylim(-0.02, 1.02)
    top.legend(fontsize=7, ncols=len(actions), loc="upper right", title="candidate (thick: "
               "the ego's maneuver)", title_fontsize=7)
    events = risk_events[(risk_events[keys] == first[keys]).all(axis=1)]
    others = sorted(set(events["other_id"]))
    for row, other in enumerate(others):
        for e in events[events["other_id"] == other].itertuples():
            bottom.barh(row, max(e.end_s - e.start_s, 0.1), left=e.start_s,
                        color=HORIZON_COLORS.get(e.horizon, "tab:gray"),
                        hatch="//" if e.expectation == "unexpected" else None,
                        edgecolor="black", lw=0.5)
    bottom.set_yticks(range(len(others)), [f"vehicle {o}" for o in others], fontsize=7)
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("risk events")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in HORIZON_COLORS.values()]
    handles.append(plt.Rectangle((0, 0), 1, 1, fill=False, hatch="//"))
    bottom.legend(handles, ["near-term", "long-horizon", "unexpected"], fontsize=7,
                  loc="upper right")
    fig.suptitle(f"{title}\nthe ego's risk: {first['setting']}, {first['noise']}, "
                 f"seed {int(first['seed'])}", fontsize=9)
    out = write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
    return out
