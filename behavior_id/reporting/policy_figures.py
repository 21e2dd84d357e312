"""Figures of the policy comparisons: ``plan.png`` of a plan, and a sweep's ``sweep.png``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.runtime.atomic_io import write_with

#: How the figures name the planner's policies (others by their own names).
POLICY_LABELS = {"mmae": "MMAE", "mmae_before_fixes": "MMAE before",
                 "constant_velocity": "const. vel.", "constant_velocity_filter": "CV filter",
                 "idm_mobil": "IDM/MOBIL", "idle": "IDLE"}
#: Bar colours of the policies, in ``behavior-id plan``'s order.
POLICY_COLORS = {"mmae": "tab:blue", "mmae_before_fixes": "tab:cyan",
                 "constant_velocity": "tab:orange",
                 "constant_velocity_filter": "tab:brown", "idm_mobil": "tab:green",
                 "idle": "tab:gray", "random": "tab:red"}


def plot_plan(summary: pd.DataFrame, path: Path, title: str) -> Path:
    """Crash rate, mean speed and lane changes per policy, with 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    x = np.arange(len(summary))
    for ax, (column, label, scale) in zip(axes, (
            ("crash_rate", "crash rate [%]", 100.0), ("mean_speed_mps", "mean speed [m/s]", 1.0),
            ("lane_changes", "lane changes per episode", 1.0)), strict=True):
        value = scale * summary[column].to_numpy()
        low = scale * summary[f"{column}_low"].to_numpy()
        high = scale * summary[f"{column}_high"].to_numpy()
        ax.bar(x, value, color=[POLICY_COLORS.get(p, "tab:purple") for p in summary["policy"]])
        ax.errorbar(x, value, yerr=[value - low, high - value], fmt="none", ecolor="black",
                    capsize=4)
        ax.set_xticks(x, [POLICY_LABELS.get(p, p) for p in summary["policy"]], rotation=30,
                      ha="right")
        ax.set_ylabel(label)
    fig.suptitle(f"{title} (95 % intervals)")
    fig.tight_layout()
    out = write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
    return out


def plot_crashes(crashes: pd.DataFrame, causes: Sequence[str], policies: list[str],
                 path: Path, title: str) -> Path:
    """The planners' crash causes (left) and what the risk map said 1 s before (right).

    Left: crashes per cause (in ``causes`` order) and planner. Right: each crash's probability
    of collision of the chosen action against its time to conflict, 1 s before the crash.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 3.8))
    y = np.arange(len(causes))
    height = 0.8 / max(len(policies), 1)
    for j, policy in enumerate(policies):
        mine = crashes[crashes["policy"] == policy]
        counts = mine["cause"].value_counts().reindex(causes, fill_value=0).to_numpy()
        color = POLICY_COLORS.get(policy, "tab:purple")
        label = POLICY_LABELS.get(policy, policy)
        left.barh(y + (j - (len(policies) - 1) / 2) * height, counts, height, color=color,
                  label=label)
        right.scatter(mine["time_to_conflict_s_1s"], mine["p_collision_1s"], color=color,
                      label=label, alpha=0.8)
    left.set_yticks(y, [c.replace("_", " ") for c in causes])
    left.invert_yaxis()
    left.set_xlabel("crashes")
    right.set_xlabel("time to conflict of the chosen action, 1 s before [s]")
    right.set_ylabel("its probability of collision")
    right.set_ylim(-0.02, 1.02)
    for ax in (left, right):
        if policies:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    out = write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
    return out


def plot_sweep(summary: pd.DataFrame, keys: list[str], path: Path, title: str) -> Path:
    """Crash rate with its 95 % interval per grid cell (rows of bars) and policy (colours)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [", ".join(str(v) for v in row) for row in
              summary[keys].drop_duplicates().itertuples(index=False)]
    policies = list(dict.fromkeys(summary["policy"]))
    fig, ax = plt.subplots(figsize=(7.5, 0.8 + 0.45 * len(labels) * max(len(policies), 1)
                                    / 2 + 0.6))
    width = 0.8 / len(policies)
    y = np.arange(len(labels))
    for k, policy in enumerate(policies):
        rows = summary[summary["policy"] == policy]
        rate = 100 * rows["crash_rate"].to_numpy()
        low = 100 * rows["crash_rate_low"].to_numpy()
        high = 100 * rows["crash_rate_high"].to_numpy()
        ax.barh(y + (k - (len(policies) - 1) / 2) * width, rate, width,
                xerr=[rate - low, high - rate], capsize=3,
                label=POLICY_LABELS.get(policy, policy))
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("crash rate [%] (95 % Wilson interval)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
    return out
