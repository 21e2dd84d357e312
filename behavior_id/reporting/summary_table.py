"""The traffic summary as a Markdown table, for the README and for reading at a glance.

``behavior-id run`` writes ``summary.md`` beside ``summary.csv``; the README's traffic tables
are those files, unchanged.
"""

from __future__ import annotations

import math

import pandas as pd

COLUMNS = ("setting", "noise", "bank", "events", "identified %", "before crossing %",
           "median latency s [p10, p90]", "within 0.5 s %", "within 1 s %",
           "misclassified %", "false alarms / vehicle-min", "position RMSE m")


def _number(value: float, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "\u2013"  # an en dash for "none"
    text = f"{value:.{digits}f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def markdown(summary: pd.DataFrame, maneuver: str = "all") -> str:
    """One Markdown row per setting, noise level and bank variant, for one maneuver row.

    Args:
        summary: A ``summary.csv`` table (:func:`behavior_id.studies.traffic.summarize`).
        maneuver: ``all``, ``left`` or ``right``.

    Returns:
        The table, ending in a newline.
    """
    rows = summary[summary["maneuver"] == maneuver]
    truth = "truth" in summary.columns  # scored against intent and against positions
    columns = (*COLUMNS[:2], "truth", *COLUMNS[2:]) if truth else COLUMNS
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows.to_dict("records"):
        latency = (f"{_number(r['median_latency_s'])} [{_number(r['p10_latency_s'])}, "
                   f"{_number(r['p90_latency_s'])}]")
        cells = [r["setting"], r["noise"], *([r["truth"]] if truth else []), r["variant"],
                 str(int(r["events"])),
                 _number(r["identified_pct"], 0), _number(r["before_crossing_pct"], 0), latency,
                 _number(r["within_0.5s_pct"], 0), _number(r["within_1s_pct"], 0),
                 _number(r["misclassified_pct"], 0),
                 _number(r["false_alarms_per_vehicle_min"]),
                 _number(r["position_rmse_m"], 3)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


RISK_COLUMNS = ("setting", "noise", "horizon", "expectation", "at fault", "avoidability",
                "events", "collisions")


def risk_markdown(risk_summary: pd.DataFrame) -> str:
    """``risk_summary.csv`` as a Markdown table, one row per taxonomy class and cell."""
    lines = ["| " + " | ".join(RISK_COLUMNS) + " |", "|" + "---|" * len(RISK_COLUMNS)]
    for r in risk_summary.to_dict("records"):
        cells = [r["setting"], r["noise"], r["horizon"], r["expectation"], r["at_fault"],
                 r["avoidability"] if isinstance(r["avoidability"], str) else "",
                 str(int(r["events"])), str(int(r["collisions"]))]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"
