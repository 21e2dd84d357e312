"""The committed results stay usable: a calibration cache that lacks a column the code now
fits would make every run, plan, sweep and render recalibrate silently (and overwrite it)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from behavior_id.studies.traffic.calibration import CALIBRATED

ROOT = Path(__file__).resolve().parents[1]
CACHES = sorted((ROOT / "results").glob("*/calibration.csv"))


def test_there_are_committed_calibrations():
    assert {p.parent.name for p in CACHES} >= {"highway", "highway_dense", "merge"}


@pytest.mark.parametrize("path", CACHES, ids=lambda p: p.parent.name)
def test_every_committed_calibration_holds_every_calibrated_column(path):
    columns = set(pd.read_csv(path).columns)
    assert set(CALIBRATED) <= columns, sorted(set(CALIBRATED) - columns)
