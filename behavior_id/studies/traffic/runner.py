"""A traffic scenario run: simulate, identify at every noise level, score, and write.

See :func:`run` for what it writes.
"""

from __future__ import annotations

import dataclasses
from contextlib import closing
from pathlib import Path

import pandas as pd

from behavior_id.config.scenario import Scenario
from behavior_id.core.scoring.traffic_metrics import LABELS
from behavior_id.core.truth.position_truth import position_truth
from behavior_id.reporting.study_figures import plot_traffic
from behavior_id.reporting.summary_table import markdown, risk_markdown
from behavior_id.runtime.atomic_io import write_csv, write_text
from behavior_id.studies.traffic.calibration import shapes
from behavior_id.studies.traffic.risk import summarize_risk
from behavior_id.studies.traffic.scoring import evaluate, evaluate_positions, summarize
from behavior_id.studies.traffic.simulation import events_of


def run(scenario: Scenario, out_dir: str | Path, *, seeds: int | None = None,
        progress: bool = True, workers: int = 1) -> pd.DataFrame:
    """Run the scenario and write its tables and figures into ``out_dir``.

    Tables: ``events.csv``, ``summary.csv`` (and as Markdown, ``summary.md``), ``tracks.csv``,
    ``confusion.csv``; with an ego (highway-env), ``risk_events.csv``, ``risk_summary.csv``
    (and ``risk_summary.md``),
    ``risk_map.csv`` (the ego's candidates per step, first seed and noise level) and, for a
    scenario that states expected risk classes, ``expectations.csv`` (each with whether the
    run produced it); figures: ``lane_change_weights.png`` and ``variants.png``.

    Args:
        scenario: The scenario.
        out_dir: Output folder.
        seeds: Override of the number of seeds.
        progress: Show progress bars.
        workers: Local worker processes for the episodes (the same bytes with any number;
            :mod:`behavior_id.studies.traffic.cells`).

    Returns:
        The summary table.
    """
    from behavior_id.studies.traffic.cells import identified

    out = Path(out_dir)
    n_seeds = scenario.seeds if seeds is None else seeds
    shape = shapes(scenario, out, progress)
    event_tables, alarm_rows, confusion_rows, track_tables = [], [], [], []
    risk_tables, map_tables = [], []
    for setting in scenario.lane_change:
        # closed on any exit, so its bar ends its line and its workers stop before an
        # interrupt reaches the command line's one-line message
        with closing(identified(scenario, setting, n_seeds, shape[setting.name], workers,
                                progress)) as cells:
            for (seed, rows, _, lanes), k, risk, estimates in cells:  # risk None: SUMO, no ego
                lane_width = lanes.typical_width
                events = events_of(rows, lane_width, round(scenario.warmup * scenario.frequency))
                label = {"scenario": scenario.scenario, "setting": setting.name,
                         "noise": scenario.noise[k].name}
                if risk is not None:
                    risk_tables.append(risk.events().assign(**label, seed=seed))
                    if seed < scenario.tracks_seeds and k == 0:
                        map_tables.append(pd.DataFrame(risk.risk_map).assign(**label, seed=seed))
                positions = position_truth(rows["vehicle"].to_numpy(), rows["step"].to_numpy(),
                                           rows["x"].to_numpy(), rows["y"].to_numpy(), lanes,
                                           scenario.dt, scenario.position_rule)
                for variant, est in estimates.items():
                    scored, fa, counts, truth = evaluate(scenario, events, est, rows, lane_width)
                    tags = {**label, "variant": variant, "seed": seed}
                    event_tables.append(scored.assign(**tags, truth="intent"))
                    alarm_rows.append({**tags, **fa, "truth": "intent"})
                    seen, fa_seen, _, _ = evaluate_positions(scenario, positions, est, rows)
                    event_tables.append(seen.assign(**tags, truth="positions"))
                    alarm_rows.append({**tags, **fa_seen, "truth": "positions"})
                    for i, name in enumerate(LABELS):
                        confusion_rows.append({**tags, "true": name,
                                               **{f"pred_{p}": int(counts[i, j])
                                                  for j, p in enumerate(LABELS)}})
                    if variant == scenario.bank.main_variant and seed < scenario.tracks_seeds:
                        track_tables.append(_track_rows(est, truth, scenario.dt, tags))
    events = pd.concat(event_tables, ignore_index=True) if event_tables else pd.DataFrame()
    front = ["scenario", "setting", "noise", "truth", "variant", "seed"]
    events = events[front + [c for c in events.columns if c not in front]]
    alarms = pd.DataFrame(alarm_rows)
    summary = summarize(events, alarms, ("setting", "noise", "truth", "variant"))
    summary.insert(0, "scenario", scenario.scenario)
    conf = (pd.DataFrame(confusion_rows).groupby(["scenario", "setting", "noise", "variant",
                                                  "true"], sort=False).sum(numeric_only=True)
            .drop(columns="seed").reset_index())
    write_csv(events, out / "events.csv")
    write_csv(summary, out / "summary.csv")
    write_text(markdown(summary), out / "summary.md")
    write_csv(conf, out / "confusion.csv")
    front = ["scenario", "setting", "noise", "seed"]
    risk_events = pd.DataFrame()
    if risk_tables:  # traffic with an ego
        risk_events = pd.concat(risk_tables, ignore_index=True)
        risk_events = risk_events[front + [c for c in risk_events.columns if c not in front]]
        write_csv(risk_events, out / "risk_events.csv")
        risk_summary = summarize_risk(risk_events, front[:3])
        write_csv(risk_summary, out / "risk_summary.csv")
        write_text(risk_markdown(risk_summary), out / "risk_summary.md")
    maps = pd.DataFrame()
    if map_tables:
        maps = pd.concat(map_tables, ignore_index=True)
        maps.insert(len(front), "t_s", maps.pop("step") * scenario.dt)
        maps = maps[front + [c for c in maps.columns if c not in front]]
        write_csv(maps, out / "risk_map.csv")
    if scenario.expect:
        found = [{**dataclasses.asdict(e), "found": e.found_in(risk_events, maps)}
                 for e in scenario.expect]
        write_csv(pd.DataFrame(found), out / "expectations.csv")
    if track_tables:
        write_csv(pd.concat(track_tables, ignore_index=True), out / "tracks.csv")
    plot_traffic(out, f"{scenario.scenario}: {n_seeds} episodes per setting, "
                      f"threshold {scenario.threshold}", scenario.bank.main_variant)
    return summary


def _track_rows(est: pd.DataFrame, truth: pd.Series, dt: float, tags: dict) -> pd.DataFrame:
    rows = est.assign(t_s=est["step"] * dt, true_state=[LABELS[i] for i in truth])
    rows = rows.rename(columns={"vehicle": "vehicle_id"}).drop(columns="step")
    front = {k: tags[k] for k in ("scenario", "setting", "noise", "seed")}
    return rows.assign(**front)[[*front, "t_s", "vehicle_id", "x_est", "vx_est", "y_est",
                                 "vy_est", "p_straight", "p_left", "p_right", "true_state"]]

