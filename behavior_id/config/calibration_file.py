"""A calibration file: the bank's settings for one kind of traffic, as replays and runs name it.

``behavior-id calibrate SOURCE`` writes one; ``behavior-id replay PATH --calibration FILE``
reads it. It is strict TOML (unknown keys are errors):

.. code-block:: toml

    source = "what it was calibrated on"
    threshold = 0.9
    [bank]          # ManeuverBankConfig keys (variants, process noise per second, gains, ...)
    stiffness = 0.33
    damping = 1.0
    [truth]         # PositionTruthRule keys (the truth from positions)
    warmup = 1.0
    [fitted]        # what the calibration measured, for reading (numbers only)
    lateral_wander_m = 0.3
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from behavior_id.config.loading import build_from_file, load_toml
from behavior_id.core.scoring.detection import DEFAULT_THRESHOLD
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.truth.position_truth import PositionTruthRule
from behavior_id.runtime.atomic_io import write_text

#: The lateral models a replay assumes when its calibration sets none: real traffic's, the
#: fit to the NGSIM development data (I-80 part A and six US-101 files,
#: ``results/calibration/ngsim_dev_A.toml``, made by the README's ``behavior-id calibrate``
#: command; a test checks they agree), rounded to three digits. The length is the sinusoidal
#: variants' (a 5 s lane change at 30 m/s). Calibrate for your traffic.
DEFAULT_SHAPE = LaneChangeShape(length=150.0, stiffness=0.501, damping=1.24,
                                keep_stiffness=0.258, keep_damping=1.92, keep_noise=0.154,
                                change_noise=0.219)


#: The main bank's structure, as the scenario files set it (README, "Detection on traffic
#: the models were not built on"): tuned on the development data, not calibrated per source.
MAIN_STRUCTURE = {"lane_weight_floor": 3e-4, "drift_ratio": 8.0, "drift_stiffness": 1.0,
                  "drift_damping": 3.0, "reversal": True}


def _replay_bank() -> ManeuverBankConfig:
    return ManeuverBankConfig(variants=("lane_target",), **MAIN_STRUCTURE)


@dataclass(frozen=True)
class Calibration:
    """The settings a replay or run takes from a calibration file.

    Attributes:
        source: What the values were calibrated on.
        threshold: Detection threshold.
        bank: Bank settings; by default only the main variant, ``lane_target``.
        truth: The rule that reads lane changes from positions.
        fitted: Numbers the calibration measured (its physical reading), kept for reading.
    """

    source: str = ""
    threshold: float = DEFAULT_THRESHOLD
    bank: ManeuverBankConfig = field(default_factory=_replay_bank)
    truth: PositionTruthRule = field(default_factory=PositionTruthRule)
    fitted: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0 < self.threshold < 1:
            raise ValueError(f"threshold must be in (0, 1); got {self.threshold!r}")
        for key, value in self.fitted.items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"fitted.{key} must be a number; got {value!r}")

    @property
    def shape(self) -> LaneChangeShape:
        """The lane-change shape: the bank's own values, else :data:`DEFAULT_SHAPE`'s."""
        return self.bank.shape(DEFAULT_SHAPE)


def load(path: str | Path) -> Calibration:
    """Read a calibration file, strictly.

    Raises:
        ConfigError: One line naming the file and the problem.
    """
    return build_from_file(Calibration, path, load_toml(path))


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value)
                                                         else ("inf" if value > 0 else "-inf"))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise ValueError(f"cannot write {value!r} to a calibration file")


def to_toml(calibration: Calibration, comment: str = "") -> str:
    """The calibration as strict TOML (``None`` values left out), readable by :func:`load`."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"source = {_value(calibration.source)}",
              f"threshold = {_value(calibration.threshold)}"]
    for table in ("bank", "truth"):
        lines += ["", f"[{table}]"]
        lines += [f"{key} = {_value(value)}" for key, value in asdict(getattr(calibration,
                                                                              table)).items()
                  if value is not None]
    lines += ["", "[fitted]"] + [f"{key} = {_value(value)}"
                                 for key, value in calibration.fitted.items()]
    return "\n".join(lines) + "\n"


def save(calibration: Calibration, path: str | Path, comment: str = "") -> Path:
    """Write a calibration file atomically."""
    return write_text(to_toml(calibration, comment), path)


__all__ = ["DEFAULT_SHAPE", "Calibration", "load", "save", "to_toml"]
