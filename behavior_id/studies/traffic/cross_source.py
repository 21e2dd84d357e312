"""What to expect on a new traffic source: the main bank on every source, side by side.

Each row of the experiment file (``experiments/cross_source.toml``) names a source's
``summary.csv`` twice: once with the models calibrated on that source's own development part
(a simulator's calibration episodes, seeds from 100 000, or a recording's development files),
and once with a calibration made elsewhere (the transfer). The study picks, from each, the
main variant's ``maneuver = all`` row at the noise level and truth it names, and writes
``cross_source.csv`` and ``cross_source.md``: the measures of ``summary.csv`` for the source's
own calibration, and the headline measures under transfer.

It reads result files only; the runs that make them are named in the experiment file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from behavior_id.config.loading import ConfigError, build_from_file
from behavior_id.reporting.summary_table import _number
from behavior_id.runtime.atomic_io import write_csv, write_text

#: The measures taken from each summary row.
MEASURES = ("events", "identified_pct", "before_crossing_pct", "median_latency_s",
            "p10_latency_s", "p90_latency_s", "within_0.5s_pct", "within_1s_pct",
            "false_alarms_per_vehicle_min", "straight_vehicle_min")
#: The measures shown for the transfer.
TRANSFER_MEASURES = ("before_crossing_pct", "median_latency_s",
                     "false_alarms_per_vehicle_min")


@dataclass(frozen=True)
class SourceRow:
    """One traffic source.

    Attributes:
        name: The row's label, e.g. ``"SUMO SL2015"``.
        own: ``summary.csv`` with the models calibrated on this source's development part
            (relative to the experiment file's folder).
        own_calibration: What that calibration was made on, in words.
        transfer: ``summary.csv`` of the same traffic with a calibration made elsewhere.
        transfer_calibration: What that one was made on.
        setting: The lane-change setting (a scenario's ``[[lane_change]]`` name); ``""`` for a
            recording, whose summary has one source row.
        noise: The noise level's name.
        truth: ``intent`` (the simulator's) or ``positions``; ``""`` for a recording (scored
            on positions only).
        evaluated_on: The evaluation data, in words (seeds, files).
    """

    name: str
    own: str
    own_calibration: str
    transfer: str
    transfer_calibration: str
    setting: str = ""
    noise: str = "white_5cm"
    truth: str = "intent"
    evaluated_on: str = ""


@dataclass(frozen=True)
class CrossSourceStudy:
    """The experiment file ``experiments/cross_source.toml``.

    Attributes:
        study: Must be ``"cross_source"``.
        variant: The bank variant shown (the main bank).
        sources: The rows.
        description: Free text.
    """

    study: str
    sources: tuple[SourceRow, ...]
    variant: str = "lane_target"
    description: str = ""

    def __post_init__(self) -> None:
        if self.study != "cross_source":
            raise ValueError(f"study must be 'cross_source'; got {self.study!r}")
        if not self.sources:
            raise ValueError("sources must name at least one source")
        names = [s.name for s in self.sources]
        if len(set(names)) != len(names):
            raise ValueError(f"sources' names must be unique; got {names}")


def load(path: str | Path, data: dict) -> CrossSourceStudy:
    """Build the study from a parsed experiment file; every summary it names must exist."""
    study = build_from_file(CrossSourceStudy, path, data)
    base = Path(path).parent
    rows = []
    for row in study.sources:
        own, transfer = base / row.own, base / row.transfer
        for file in (own, transfer):
            if not file.is_file():
                raise ConfigError(f"{path}: source {row.name!r}: {file}: no such file (run "
                                  f"the command the experiment file names beside it)")
        rows.append(SourceRow(**{**row.__dict__, "own": str(own), "transfer": str(transfer)}))
    return CrossSourceStudy(study.study, tuple(rows), study.variant, study.description)


def pick(summary: pd.DataFrame, row: SourceRow, variant: str, file: str) -> pd.Series:
    """The one summary row a source row names.

    Raises:
        ConfigError: If none or several rows match.
    """
    keep = (summary["variant"] == variant) & (summary["maneuver"] == "all") & (
        summary["noise"] == row.noise)
    if row.setting:
        keep &= summary["setting"] == row.setting
    if row.truth and "truth" in summary.columns:
        keep &= summary["truth"] == row.truth
    found = summary[keep]
    if len(found) != 1:
        raise ConfigError(f"{file}: {len(found)} rows for variant={variant!r}, "
                          f"setting={row.setting!r}, noise={row.noise!r}, truth={row.truth!r} "
                          f"(expected one)")
    return found.iloc[0]


def table(study: CrossSourceStudy) -> pd.DataFrame:
    """One row per source: its own-calibration measures and the transfer's headline ones."""
    records = []
    for row in study.sources:
        own = pick(pd.read_csv(row.own), row, study.variant, row.own)
        transfer = pick(pd.read_csv(row.transfer), row, study.variant, row.transfer)
        records.append({"source": row.name, "evaluated_on": row.evaluated_on,
                        "truth": row.truth or "positions",
                        "calibrated_on": row.own_calibration,
                        **{m: own[m] for m in MEASURES},
                        "transfer_calibrated_on": row.transfer_calibration,
                        **{f"transfer_{m}": transfer[m] for m in TRANSFER_MEASURES}})
    return pd.DataFrame(records)


def markdown(frame: pd.DataFrame) -> str:
    """The table as Markdown: own calibration, then transfer."""
    head = ["traffic", "evaluated on", "truth", "calibrated on", "events",
            "before crossing %", "median latency s [p10, p90]", "within 0.5 s / 1 s %",
            "false alarms / vehicle-min", "straight vehicle-min", "transfer: calibrated on",
            "transfer: before crossing %", "transfer: median latency s",
            "transfer: false alarms / vehicle-min"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in frame.to_dict("records"):
        cells = [r["source"], r["evaluated_on"], r["truth"], r["calibrated_on"],
                 str(int(r["events"])), _number(r["before_crossing_pct"], 0),
                 f"{_number(r['median_latency_s'])} [{_number(r['p10_latency_s'])}, "
                 f"{_number(r['p90_latency_s'])}]",
                 f"{_number(r['within_0.5s_pct'], 0)} / {_number(r['within_1s_pct'], 0)}",
                 _number(r["false_alarms_per_vehicle_min"]),
                 _number(r["straight_vehicle_min"], 0), r["transfer_calibrated_on"],
                 _number(r["transfer_before_crossing_pct"], 0),
                 _number(r["transfer_median_latency_s"]),
                 _number(r["transfer_false_alarms_per_vehicle_min"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run(study: CrossSourceStudy, out_dir: str | Path, seeds: int | None = None,
        progress: bool = True) -> pd.DataFrame:
    """Write ``cross_source.csv`` and ``cross_source.md`` into ``out_dir``.

    Raises:
        ConfigError: If ``seeds`` is given (the study reads results; it runs no episodes).
    """
    if seeds is not None:
        raise ConfigError("--seeds does not apply to cross_source (it reads the summaries of "
                          "runs; rerun those with --seeds)")
    frame = table(study)
    out = Path(out_dir)
    write_csv(frame, out / "cross_source.csv")
    write_text(markdown(frame), out / "cross_source.md")
    return frame
