"""The left/right asymmetry study: mirror images, the phase convention, the unshifted Jacobian."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from behavior_id.config.loading import load_toml
from behavior_id.core.models.lane_change import SinusoidalLaneChange
from behavior_id.studies.synthetic import asymmetry

ROOT = Path(__file__).resolve().parents[1]


def study():
    path = ROOT / "experiments" / "asymmetry.toml"
    return asymmetry.load(path, load_toml(path))


def test_the_papers_phase_shifted_left_model_is_the_mirror_of_the_right_one():
    """vy of y = (w/2) cos(pi dx / L - pi) along x: -(w pi vx / 2L) sin(pi dx / L - pi)."""
    w, L, vx, dt = 3.7, 150.0, 10.0, 0.1
    left, right = SinusoidalLaneChange("left", w, L), SinusoidalLaneChange("right", w, L)
    for x in (0.0, 20.0, 75.0, 149.0):
        state = np.array([x, vx, 0.3, 0.1])
        shifted = -(w * math.pi * vx / (2 * L)) * math.sin(math.pi * (x + vx * dt) / L - math.pi)
        assert left.transition(state, dt)[3] == pytest.approx(shifted, abs=1e-14)
        assert right.transition(state * [1, 1, -1, -1], dt)[3] == pytest.approx(-shifted,
                                                                                 abs=1e-14)


@pytest.mark.parametrize("jacobian", ["exact", "printed"])
def test_mirrored_draws_give_mirror_images(jacobian):
    s = study()
    row = asymmetry.cell(s.stage1(jacobian, "mirrored", 0.1), s.cases[0], 8)
    assert row["max_mirror_weight_error"] < 1e-12
    assert row["right_minus_left_mean_s"] == 0.0


def test_an_unshifted_left_jacobian_breaks_the_mirror():
    s = study()
    row = asymmetry.cell(s.stage1("printed_unshifted", "mirrored", 0.1), s.cases[0], 8)
    assert row["max_mirror_weight_error"] > 1e-3


def test_the_study_writes_its_table(tmp_path):
    table = asymmetry.run(study(), tmp_path, seeds=3, progress=False)
    assert list(table.columns) == asymmetry.COLUMNS
    assert len(table) == 2 * 3 * 2 * 2  # cases x jacobians x draws x dts
    assert (tmp_path / "asymmetry.md").read_text().startswith("| case |")
