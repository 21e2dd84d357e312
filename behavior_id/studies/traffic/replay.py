"""Replay of recorded traffic: every track's maneuvers, scored against its positions' truth.

``behavior-id replay PATH`` reads a recording (:mod:`behavior_id.adapters.recordings`), and
for each road in it:

1. projects every position into the road frame of its lane map;
2. reads the truth from positions (:mod:`behavior_id.core.truth.position_truth`): lane changes,
   bounces, aborted excursions, straight driving;
3. runs the bank variants of the calibration through the testbed's one step path
   (:class:`~behavior_id.core.tracking.traffic_identifier.TrafficIdentifier`), with seeded white
   noise of ``--noise`` metres added to the positions as the simulated studies do. The tracks of a
   recording are independent, so they are stepped side by side by their age (sample ``k`` of
   every track at once), which keeps the bank's batch as wide as the number of tracks: the
   results are those of stepping them in recorded time, because no filter sees another's;
4. scores each variant as the simulated studies do (:func:`~.scoring.score`).

It writes ``tracks.csv``, ``events.csv``, ``summary.csv`` and ``summary.md``, and the figures
``lane_change_weights.png`` and ``latency_histograms.png``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from behavior_id.config.calibration_file import Calibration
from behavior_id.config.loading import ConfigError
from behavior_id.core.tracking.measurement_noise import MeasurementNoise, NoiseModel
from behavior_id.core.tracking.recording import Recording
from behavior_id.core.tracking.tracked_bank import TrackedBank
from behavior_id.core.tracking.traffic_identifier import TrafficIdentifier
from behavior_id.core.truth.position_truth import PositionTruth, position_truth
from behavior_id.reporting.summary_table import markdown
from behavior_id.runtime.atomic_io import write_csv, write_text
from behavior_id.studies.traffic.identification import ESTIMATE_COLUMNS
from behavior_id.studies.traffic.scoring import score, summarize

#: Columns of ``tracks.csv``.
TRACK_COLUMNS = ["road", "track_id", "t", "x", "vx", "y", "vy", "p_straight", "p_left",
                 "p_right", "variant"]
#: Columns of ``events.csv`` before the per-variant identification times.
EVENT_COLUMNS = ["road", "track_id", "onset_s", "crossing_s", "end_s", "direction", "label"]


def full_grid(recording: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every track's samples on its whole grid, from its first to its last sample.

    Returns:
        ``track`` and ``step`` per grid row (sorted by track, then step), the index of the
        recorded row at each grid row (-1 where the track was not recorded), and each
        track's first step.
    """
    step = recording.step()
    track = recording.track
    first = np.full(recording.n_tracks, np.iinfo(np.int64).max)
    last = np.full(recording.n_tracks, -1)
    np.minimum.at(first, track, step)
    np.maximum.at(last, track, step)
    present = last >= 0
    length = np.where(present, last - first + 1, 0)
    offset = np.concatenate([[0], np.cumsum(length)[:-1]])
    grid_track = np.repeat(np.arange(recording.n_tracks), length)
    grid_step = np.arange(length.sum()) - np.repeat(offset, length) + np.repeat(
        np.where(present, first, 0), length)
    source = np.full(len(grid_track), -1, dtype=np.int64)
    source[offset[track] + step - first[track]] = np.arange(recording.n_rows)
    return grid_track, grid_step, source, first


def identify_by_age(identifier: TrafficIdentifier, track: np.ndarray, step: np.ndarray,
                    first: np.ndarray, road: np.ndarray, direction: np.ndarray,
                    progress: Callable[[int], None] | None = None) -> dict[str, pd.DataFrame]:
    """Step every track's samples through ``identifier`` by age, all tracks side by side.

    Args:
        identifier: The noise and the bank variants.
        track, step: Grid rows (from :func:`full_grid`), sorted by track then step.
        first: Each track's first step.
        road: Road-frame positions of the grid rows ``(n, 2)`` (NaN: not recorded).
        direction: +1 or -1 per track.
        progress: Called with the number of vehicle-steps done after each age.

    Returns:
        Per variant, the estimate table (:data:`ESTIMATE_COLUMNS`, ``vehicle`` the track
        index), row for row the grid rows.
    """
    n = len(track)
    age = step - first[track]
    # grid row of (track, age): the track's first row plus its age
    start = np.zeros(len(first), dtype=np.int64)
    start[track[::-1]] = np.arange(n)[::-1]  # the first of each track's rows
    order = np.argsort(age, kind="stable")  # by age, tracks in order within an age
    cuts = np.flatnonzero(np.diff(age[order])) + 1
    values = {name: np.full((n, 7), np.nan) for name in identifier.banks}
    a = 0

    def collect(name: str, tracked: TrackedBank) -> None:
        b = tracked.bank
        rows = start[tracked.ids] + a
        out = values[name]
        out[rows, :3] = b.maneuver_weights
        out[rows, 3:] = b.x

    for rows in np.split(order, cuts) if n else []:
        a = int(age[rows[0]])
        ids = track[rows]
        identifier.step(ids, road[rows], direction[ids], after=collect)
        if progress is not None:
            progress(len(rows))
    frames = {}
    for name, table in values.items():
        frame = pd.DataFrame(table, columns=ESTIMATE_COLUMNS[2:])
        frame.insert(0, "vehicle", track)
        frame.insert(0, "step", step)
        frames[name] = frame
    return frames


def replay_recording(recording: Recording, calibration: Calibration, noise: NoiseModel,
                     rng: np.random.Generator, progress: bool = True
                     ) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Identify and score one recording.

    Returns:
        ``tracks`` (:data:`TRACK_COLUMNS`), ``events`` (one row per truth event, with each
        variant's identification time), the detections and the false-alarm counts per
        variant (for :func:`~.scoring.summarize`).
    """
    track, step, source, first = full_grid(recording)
    road = np.full((len(track), 2), np.nan)
    road[source >= 0] = recording.lanes.to_road(recording.xy)[source[source >= 0]]
    truth: PositionTruth = position_truth(track, step, road[:, 0], road[:, 1],
                                          recording.lanes, recording.dt, calibration.truth)
    direction = (np.ones(recording.n_tracks) if recording.direction is None
                 else np.asarray(recording.direction, dtype=np.float64))
    identifier = TrafficIdentifier(calibration.bank, recording.lanes, recording.dt,
                                   calibration.shape, MeasurementNoise(noise, rng))
    with tqdm(total=len(track), desc=f"{recording.name} identify", unit="vehicle-step",
              unit_scale=True, disable=not progress) as bar:
        estimates = identify_by_age(identifier, track, step, first, road, direction,
                                    bar.update)
    t0 = float(np.min(recording.t))
    events = pd.DataFrame(truth.events)
    scored_events = pd.DataFrame({
        "vehicle": events["track"].astype(np.int64), "onset": events["onset"],
        "crossing": events["crossing"], "end": events["end"],
        "direction": events["direction"], "scored": events["label"] == "lane_change"})
    dt = recording.dt
    warmup, grace = round(calibration.truth.warmup / dt), round(calibration.truth.grace / dt)
    ids = recording.track_ids
    table = pd.DataFrame({
        "road": recording.name, "track_id": ids[events["track"].astype(np.int64)],
        "onset_s": t0 + events["onset"] * dt,
        "crossing_s": np.where(events["crossing"] >= 0, t0 + events["crossing"] * dt, np.nan),
        "end_s": t0 + events["end"] * dt,
        "direction": np.where(events["direction"] > 0, "left", "right"),
        "label": events["label"]}, columns=EVENT_COLUMNS)
    detections, alarms, tracks = [], [], []
    for name, est in estimates.items():
        found, fa, _, _ = score(est, road, scored_events, truth.straight, dt, warmup, grace,
                                calibration.threshold)
        found = found.assign(road=recording.name, variant=name,
                             onset_s=found["onset_s"] + t0,
                             crossing_s=found["crossing_s"] + t0, end_s=found["end_s"] + t0,
                             detected_s=found["detected_s"] + t0,
                             vehicle_id=ids[found["vehicle_id"].astype(np.int64)])
        detections.append(found)
        alarms.append({"road": recording.name, "variant": name, **fa})
        at = dict(zip(zip(found["vehicle_id"], found["onset_s"], strict=True),
                      found["detected_s"], strict=True))
        table[f"{name}_identified_s"] = [at.get((tid, onset), np.nan) for tid, onset in
                                         zip(table["track_id"], table["onset_s"], strict=True)]
        tracks.append(pd.DataFrame({
            "road": recording.name, "track_id": ids[est["vehicle"].to_numpy()],
            "t": t0 + est["step"].to_numpy() * dt, "x": est["x_est"], "vx": est["vx_est"],
            "y": est["y_est"], "vy": est["vy_est"], "p_straight": est["p_straight"],
            "p_left": est["p_left"], "p_right": est["p_right"], "variant": name}))
    return (pd.concat(tracks, ignore_index=True), table, pd.concat(detections, ignore_index=True),
            pd.DataFrame(alarms))


def replay(recordings: Sequence[Recording], calibration: Calibration, out_dir: str | Path, *,
           noise_std: float = 0.0, seed: int = 0, source: str = "",
           progress: bool = True, tracks: bool = True) -> pd.DataFrame:
    """Replay recordings, write the tables and figures, and return the summary.

    Args:
        recordings: The recording's roads (one per road or driving direction).
        calibration: Bank settings, truth rule and threshold.
        out_dir: Output folder.
        noise_std: White position noise added before the bank [m].
        seed: Seed of the noise (``numpy.random.default_rng([seed, road index])``).
        source: What was replayed, for the summary's ``source`` column.
        progress: Show progress bars.
        tracks: Write ``tracks.csv`` (per track and sample).

    Returns:
        The summary (one row per variant and maneuver).
    """
    if not noise_std >= 0:
        raise ConfigError(f"--noise must be >= 0; got {noise_std!r}")
    noise = NoiseModel(white_std=noise_std)
    label = f"white_{noise_std * 100:g}cm" if noise_std > 0 else "none"
    outputs = [replay_recording(r, calibration, noise, np.random.default_rng([seed, i]),
                                progress) for i, r in enumerate(recordings)]
    estimates, events, detections, alarms = (pd.concat(parts, ignore_index=True)
                                             for parts in zip(*outputs, strict=True))
    keys = {"source": source or recordings[0].name, "noise": label}
    detections, alarms = detections.assign(**keys), alarms.assign(**keys)
    summary = summarize(detections, alarms, ("source", "noise", "variant"))
    out = Path(out_dir)
    if tracks:
        write_csv(estimates, out / "tracks.csv")
    write_csv(events, out / "events.csv")
    write_csv(summary, out / "summary.csv")
    write_text(markdown(summary.rename(columns={"source": "setting"})), out / "summary.md")
    from behavior_id.reporting.study_figures import plot_replay

    plot_replay(out, estimates, events, detections.assign(setting=keys["source"]),
                calibration.bank.main_variant if calibration.bank.main_variant
                in set(estimates["variant"]) else estimates["variant"].iloc[0],
                f"replay of {keys['source']}, noise {label}")
    return summary
