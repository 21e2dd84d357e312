"""Lane-change identification in traffic: simulated (scenario files) or recorded.

* :mod:`behavior_id.config.scenario`: the scenario file's schema (``scenarios/*.toml``),
  re-exported here;
* :mod:`.simulation`: one recorded highway-env or SUMO episode per seed and setting;
* :mod:`.calibration`: the lane-change shape of the traffic, and its cache;
* :mod:`.lateral_calibration`: the lane-target models fitted to a scenario's or recordings'
  positions;
* :mod:`.identification`: every bank variant on an episode at a noise level;
* :mod:`.risk`: risk labels, the ego against every tracked vehicle at every step;
* :mod:`.cells`: one seed's episode, identified and risk-rated, in a worker process;
* :mod:`.scoring`: detections, false alarms and the summary;
* :mod:`.runner`: a scenario run, writing its tables and figures;
* :mod:`.replay`: recorded trajectories through the same banks and scores.
"""

from behavior_id.config.scenario import (
    Actor,
    ExpectedRisk,
    LaneChangeSetting,
    NoiseLevel,
    Scenario,
    load,
)
from behavior_id.studies.traffic.calibration import calibrate, calibration_path, shapes
from behavior_id.studies.traffic.runner import run
from behavior_id.studies.traffic.scoring import evaluate, summarize
from behavior_id.studies.traffic.simulation import events_of, record

__all__ = ["Actor", "ExpectedRisk", "LaneChangeSetting", "NoiseLevel", "Scenario", "calibrate",
           "calibration_path", "evaluate", "events_of", "load", "record", "run", "shapes",
           "summarize"]
