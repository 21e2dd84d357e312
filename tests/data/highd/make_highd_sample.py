"""Write the synthetic highD recording ``01_*.csv`` beside this script (reruns byte for byte).

highD's licence forbids redistributing its data, so this recording is made up: six vehicles
on a straight road of 3 + 3 lanes in the exact published layout of a highD recording
(``01_tracks.csv``, ``01_tracksMeta.csv``, ``01_recordingMeta.csv``: the same columns in the
same order, image coordinates with ``y`` down, ``(x, y)`` the bounding box's upper-left
corner, 25 Hz). Upper lanes (ids 2, 3, 4; drivingDirection 1) drive towards ``-x``, lower
lanes (6, 7, 8; drivingDirection 2) towards ``+x``. Each direction has a vehicle keeping its
lane, one changing to the left and one (a truck) changing to the right; a lane change is a
quintic lateral move of one lane width over 4 s. Neighbour ids, headways and sight distances
are computed from these vehicles as highD defines them (0 where there is none).

Usage: ``python tests/data/highd/make_highd_sample.py``
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
RATE = 25
IMAGE_LENGTH = 420.0
UPPER = np.array([7.80, 11.55, 15.30, 19.05])
LOWER = np.array([22.10, 25.85, 29.60, 33.35])
MARKINGS = np.concatenate([UPPER, LOWER])
FRAMES = 250
#: id, drivingDirection, first lane, last lane, initial frame, speed [m/s], length, width,
#: class, x of the centre at the first frame
VEHICLES = (
    (1, 1, 3, 3, 1, 30.0, 4.6, 1.9, "Car", 410.0),
    (2, 1, 2, 3, 11, 27.0, 4.3, 1.8, "Car", 410.0),
    (3, 1, 4, 3, 21, 22.0, 16.0, 2.5, "Truck", 260.0),
    (4, 2, 7, 7, 1, 32.0, 4.8, 2.0, "Car", 10.0),
    (5, 2, 8, 7, 11, 29.0, 4.5, 1.9, "Car", 10.0),
    (6, 2, 6, 7, 21, 23.0, 15.5, 2.5, "Truck", 170.0),
)
LANE_CHANGE_START, LANE_CHANGE_TIME = 3.0, 4.0


def lane_centre(lane: int) -> float:
    """Image y of a lane's centre: lane k lies between markings k - 1 and k (1-based)."""
    return 0.5 * (MARKINGS[lane - 2] + MARKINGS[lane - 1])


def lane_of(y: np.ndarray) -> np.ndarray:
    """highD's laneId of image y positions."""
    return np.searchsorted(MARKINGS, y) + 1


def vehicle_rows(vid, direction, lane0, lane1, first, speed, length, width, cls, x0):
    t = np.arange(FRAMES) / RATE
    sign = -1.0 if direction == 1 else 1.0
    x = x0 + sign * speed * t
    tau = np.clip((t - LANE_CHANGE_START) / LANE_CHANGE_TIME, 0.0, 1.0)
    blend = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    y = lane_centre(lane0) + (lane_centre(lane1) - lane_centre(lane0)) * blend
    return pd.DataFrame({"frame": first + np.arange(FRAMES), "id": vid, "xc": x, "yc": y,
                         "width": length, "height": width,
                         "xVelocity": np.gradient(x, t), "yVelocity": np.gradient(y, t),
                         "direction": direction})


def neighbour_column(prefix: str, column: str) -> str:
    """``precedingId`` for the own lane, ``leftPrecedingId`` for the left one, ..."""
    return prefix + column[0].upper() + column[1:] if prefix else column


def smallest_positive(values: pd.Series) -> float:
    """The smallest value > 0, or -1 (highD's "none")."""
    return float(values[values > 0].min()) if (values > 0).any() else -1.0


def main() -> None:
    rows = pd.concat([vehicle_rows(*v) for v in VEHICLES], ignore_index=True)
    rows["xAcceleration"] = rows.groupby("id")["xVelocity"].transform(
        lambda v: pd.Series(np.gradient(v.to_numpy(), 1 / RATE), index=v.index))
    rows["yAcceleration"] = rows.groupby("id")["yVelocity"].transform(
        lambda v: pd.Series(np.gradient(v.to_numpy(), 1 / RATE), index=v.index))
    rows["laneId"] = lane_of(rows["yc"].to_numpy())
    sign = np.where(rows["direction"] == 1, -1.0, 1.0)
    rows["frontSightDistance"] = np.where(sign > 0, IMAGE_LENGTH - rows["xc"], rows["xc"])
    rows["backSightDistance"] = np.where(sign > 0, rows["xc"], IMAGE_LENGTH - rows["xc"])
    neighbours = ("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
                  "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId")
    for column in (*neighbours, "dhw", "thw", "ttc", "precedingXVelocity"):
        rows[column] = 0.0
    for at in rows.groupby("frame").groups.values():
        here = rows.loc[at]
        for i, me in here.iterrows():
            forward = (here["xc"] - me["xc"]) * (-1.0 if me["direction"] == 1 else 1.0)
            gap = forward.abs() - 0.5 * (here["width"] + me["width"])
            # left of travel: towards the median, lane id - 1 (lower) or + 1 (upper)
            left = me["laneId"] + (1 if me["direction"] == 1 else -1)
            right = me["laneId"] - (1 if me["direction"] == 1 else -1)
            for lane, prefix in ((me["laneId"], ""), (left, "left"), (right, "right")):
                same = ((here["laneId"] == lane) & (here["direction"] == me["direction"])
                        & (here["id"] != me["id"]))
                ahead = same & (forward > 0) & (gap > 0 if prefix else True)
                behind = same & (forward < 0) & (gap > 0 if prefix else True)
                if ahead.any():
                    k = forward[ahead].idxmin()
                    rows.loc[i, neighbour_column(prefix, "precedingId")] = here.loc[k, "id"]
                    if not prefix:
                        dhw = gap[k]
                        v, v_lead = abs(me["xVelocity"]), abs(here.loc[k, "xVelocity"])
                        rows.loc[i, "dhw"] = dhw
                        rows.loc[i, "thw"] = dhw / v
                        rows.loc[i, "ttc"] = dhw / (v - v_lead) if v > v_lead else 0.0
                        rows.loc[i, "precedingXVelocity"] = here.loc[k, "xVelocity"]
                if behind.any():
                    k = forward[behind].idxmax()
                    rows.loc[i, neighbour_column(prefix, "followingId")] = here.loc[k, "id"]
                if prefix:
                    beside = same & (gap <= 0)
                    if beside.any():
                        rows.loc[i, prefix + "AlongsideId"] = here.loc[beside, "id"].iloc[0]
    rows["x"] = rows["xc"] - 0.5 * rows["width"]
    rows["y"] = rows["yc"] - 0.5 * rows["height"]
    tracks = rows[["frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity",
                   "xAcceleration", "yAcceleration", "frontSightDistance", "backSightDistance",
                   "dhw", "thw", "ttc", "precedingXVelocity", *neighbours, "laneId"]].copy()
    for column in (*neighbours, "laneId"):
        tracks[column] = tracks[column].astype(int)
    tracks.to_csv(HERE / "01_tracks.csv", index=False, float_format="%.2f",
                  lineterminator="\n")

    meta = []
    for vid, direction, _, _, first, _, length, width, cls, _ in VEHICLES:
        mine = rows[rows["id"] == vid]
        speed = mine["xVelocity"].abs()
        meta.append({"id": vid, "width": length, "height": width, "initialFrame": first,
                     "finalFrame": first + FRAMES - 1, "numFrames": FRAMES, "class": cls,
                     "drivingDirection": direction,
                     "traveledDistance": abs(mine["xc"].iloc[-1] - mine["xc"].iloc[0]),
                     "minXVelocity": speed.min(), "maxXVelocity": speed.max(),
                     "meanXVelocity": speed.mean(), "minDHW": smallest_positive(mine["dhw"]),
                     "minTHW": smallest_positive(mine["thw"]),
                     "minTTC": smallest_positive(mine["ttc"]),
                     "numLaneChanges": int(np.count_nonzero(np.diff(mine["laneId"])))})
    meta = pd.DataFrame(meta)
    meta.to_csv(HERE / "01_tracksMeta.csv", index=False, float_format="%.2f",
                lineterminator="\n")
    last_frame = int(rows["frame"].max())
    recording = pd.DataFrame([{
        "id": 1, "frameRate": RATE, "locationId": 2, "speedLimit": -1.0, "month": "09.2017",
        "weekDay": "Wed", "startTime": "08:38", "duration": last_frame / RATE,
        "totalDrivenDistance": meta["traveledDistance"].sum(),
        "totalDrivenTime": meta["numFrames"].sum() / RATE, "numVehicles": len(meta),
        "numCars": int((meta["class"] == "Car").sum()),
        "numTrucks": int((meta["class"] == "Truck").sum()),
        "upperLaneMarkings": ";".join(f"{m:.2f}" for m in UPPER),
        "lowerLaneMarkings": ";".join(f"{m:.2f}" for m in LOWER)}])
    recording.to_csv(HERE / "01_recordingMeta.csv", index=False, float_format="%.2f",
                     lineterminator="\n")


if __name__ == "__main__":
    main()
