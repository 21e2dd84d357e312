"""Convert the NGSIM I-80 development file into the shipped samples (reruns byte for byte).

Reads ``/work/shared/data/ngsim_i80/ngsim_i80_straight_dev.csv.gz`` (or the path given as the
first argument) and writes, beside this script:

* ``i80_dev_road_frame.csv.gz``: the testbed's road-frame CSV (``docs/road_frame_csv.md``),
  ``track_id`` = ``vehicle_id``, ``t`` = ``t_s``, ``x`` = ``x_m``, ``y`` = ``y_m``, ``lane`` =
  ``lane`` (all rows, values unchanged; the source is already in a road frame, x along
  travel, y to the left, lane growing to the left);
* ``i80_dev_A.csv.gz`` and ``i80_dev_B.csv.gz``: the same rows split in two halves by vehicle
  (NGSIM Vehicle_ID ``vehicle_id // 100``, all even in this file, is ``0`` or ``2`` modulo 4):
  part A to calibrate on, part B to evaluate on;
* ``i80_dev_lanes.csv``: its lane map, ``lane, centre, width`` = the source's ``lane``,
  ``lane_centre_m`` (the lane's median y), ``lane_width_m`` (3.66 m);
* ``i80_dev_ngsim_layout.csv.gz``: some of the same rows back-converted to NGSIM's published
  trajectory layout (18 columns, feet): ``Vehicle_ID`` = ``vehicle_id // 100``, ``Frame_ID`` =
  ``10 t_s``, ``Global_Time`` = 1113433200000 + 100 ``Frame_ID`` (ms; 2005-04-13 16:00 PDT,
  the period's start), ``Local_X`` = ``-y_m / 0.3048``, ``Local_Y`` = ``x_m / 0.3048``,
  ``Lane_ID`` = ``3 - lane``, ``Total_Frames`` = the vehicle's rows, ``v_Vel`` / ``v_Acc`` =
  central differences of ``Local_Y`` over time (ft/s, ft/s^2). Not in the source, and so
  made up: ``Global_X`` = ``Local_X`` + 6042000, ``Global_Y`` = ``Local_Y`` + 2133000,
  ``v_Length`` 15 ft, ``v_Width`` 6 ft, ``v_Class`` 2 (car), ``Preceding``, ``Following`` 0,
  ``Space_Headway``, ``Time_Headway`` 0. Vehicles: :data:`NGSIM_VEHICLES` (398 has two pieces
  8.7 s apart, 1350 two pieces with one missing frame between them).

Gzip streams are written with mtime 0, so a rerun reproduces the files exactly.

Usage: ``python tests/data/ngsim_i80/convert_i80_dev.py [SOURCE]``
"""

from __future__ import annotations

import gzip
import io
import sys
from pathlib import Path

import numpy as np
import pandas as pd

SOURCE = Path("/work/shared/data/ngsim_i80/ngsim_i80_straight_dev.csv.gz")
HERE = Path(__file__).resolve().parent
FOOT = 0.3048
PERIOD_START_MS = 1113433200000
#: NGSIM Vehicle_IDs put in the NGSIM-layout sample (lanes 0, 1, 2 of the source).
NGSIM_VEHICLES = (80, 116, 144, 224, 232, 398, 1350)


def write_gzip(path: Path, text: str) -> None:
    """Write text gzip-compressed with a fixed header (mtime 0, no file name)."""
    with open(path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0,
                                                filename="") as stream:
        stream.write(text.encode("utf-8"))


def main(source: Path = SOURCE) -> None:
    df = pd.read_csv(source)
    road = pd.DataFrame({"track_id": df["vehicle_id"], "t": df["t_s"].map("{:.1f}".format),
                         "x": df["x_m"].map("{:.2f}".format),
                         "y": df["y_m"].map("{:.2f}".format), "lane": df["lane"]})
    write_gzip(HERE / "i80_dev_road_frame.csv.gz", road.to_csv(index=False, lineterminator="\n"))
    part = (df["vehicle_id"] // 100) % 4
    for name, rest in (("A", 0), ("B", 2)):
        write_gzip(HERE / f"i80_dev_{name}.csv.gz",
                   road[part.to_numpy() == rest].to_csv(index=False, lineterminator="\n"))
    lanes = (df.groupby("lane")[["lane_centre_m", "lane_width_m"]].first().reset_index()
             .rename(columns={"lane_centre_m": "centre", "lane_width_m": "width"}))
    (HERE / "i80_dev_lanes.csv").write_text(lanes.to_csv(index=False, lineterminator="\n"))

    sel = df[(df["vehicle_id"] // 100).isin(NGSIM_VEHICLES)].copy()
    sel["Vehicle_ID"] = sel["vehicle_id"] // 100
    frame = np.rint(sel["t_s"].to_numpy() * 10).astype(np.int64)
    local_x = -sel["y_m"].to_numpy() / FOOT
    local_y = sel["x_m"].to_numpy() / FOOT
    vel = np.zeros(len(sel))
    acc = np.zeros(len(sel))
    for _, rows in sel.groupby("vehicle_id").indices.items():
        t = sel["t_s"].to_numpy()[rows]
        vel[rows] = np.gradient(local_y[rows], t)
        acc[rows] = np.gradient(vel[rows], t)
    out = pd.DataFrame({
        "Vehicle_ID": sel["Vehicle_ID"].to_numpy(),
        "Frame_ID": frame,
        "Total_Frames": sel.groupby("Vehicle_ID")["t_s"].transform("size").to_numpy(),
        "Global_Time": PERIOD_START_MS + 100 * frame,
        "Local_X": local_x, "Local_Y": local_y,
        "Global_X": local_x + 6042000.0, "Global_Y": local_y + 2133000.0,
        "v_Length": 15.0, "v_Width": 6.0, "v_Class": 2,
        "v_Vel": vel, "v_Acc": acc,
        "Lane_ID": 3 - sel["lane"].to_numpy(),
        "Preceding": 0, "Following": 0, "Space_Headway": 0.0, "Time_Headway": 0.0,
    })
    buffer = io.StringIO()
    out.to_csv(buffer, index=False, float_format="%.3f", lineterminator="\n")
    write_gzip(HERE / "i80_dev_ngsim_layout.csv.gz", buffer.getvalue())


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else SOURCE)
