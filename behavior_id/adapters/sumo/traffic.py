"""SUMO as a live traffic source: one recorded episode, in the testbed's recording format.

:func:`record_episode` builds the road (:mod:`behavior_id.adapters.sumo.network`), writes the
traffic's routes, runs SUMO in this process through **libsumo** (:func:`running`) and records every
vehicle on the observed stretch at every step, with the lane truth of
:mod:`behavior_id.adapters.sumo.intent`. The output is that of
:func:`behavior_id.adapters.highway.traffic_recording.record_episode` without an ego: SUMO's
``x``/``y`` frame is right-handed with ``y`` to the left of ``x`` (ISO 8855 already), so world
positions are SUMO's as they are, and the road frame is the lane map's ``(s, d)``.

**Traffic.** One vType carries the lane-change model and its parameters: ``SL2015`` with
``maxSpeedLat`` and ``lcSigma`` (and ``--lateral-resolution``), or ``LC2013`` with SUMO's
continuous lane change (``--lanechange.duration``), plus the scenario's ``vtype`` attributes;
the vehicles otherwise have SUMO's defaults (Krauss car following, ``speedFactor`` normal with
mean 1 and deviation 0.1, 5 m long). One flow inserts ``flow`` vehicles per hour, evenly
spaced, on a random lane at the largest safe speed, along the whole edge chain. SUMO checks
the routes against its schema (``--xml-validation.routes local``), so an unknown vType
attribute is an error. Collisions do not remove vehicles (``--collision.action warn``) and
stuck vehicles are never teleported.

**Positions.** SUMO's vehicle position (``VAR_POSITION``) is the middle of its front bumper.
SUMO moves a vehicle sideways as a whole (its lateral offset ``posLat`` is one number for the
body; the heading shown during a lane change is only drawn), so that point's lateral position
is the vehicle's.

**Steps.** The simulation steps ``scenario.dt`` with ``--seed seed``; after
``sumo.warmup`` seconds of filling the road (its steps are simulated and the lane truth is
followed, but nothing is recorded) come steps ``0 .. scenario.steps``. Vehicles are read
through variable subscriptions (one per vehicle at its departure,
``getAllSubscriptionResults`` once per step); only the lane-change states are getter calls,
for the vehicles that need them (:meth:`.LaneChangeIntent.needs_state`), since libsumo cannot
subscribe to them.

libsumo runs one simulation per process: :func:`running` refuses to start a second one and
closes its own on every exit, errors included.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.sax.saxutils import quoteattr

import numpy as np
import traci.constants as tc

from behavior_id.adapters.sumo.intent import LaneChangeIntent
from behavior_id.adapters.sumo.network import SumoNetwork, build_network
from behavior_id.core.roads.lane_map import LaneMap

if TYPE_CHECKING:  # the adapters take the scenario's types without importing the studies
    from behavior_id.config.scenario import LaneChangeSetting, Scenario, SumoRoad

#: The fields :func:`record_episode` returns, in order.
RECORD_FIELDS = ("step", "vehicle", "x", "y", "world_x", "world_y", "direction", "lane",
                 "target", "side", "target_offset", "speed", "crashed")
#: The vehicle variables subscribed to.
VARIABLES = (tc.VAR_POSITION, tc.VAR_LANE_INDEX, tc.VAR_LANEPOSITION_LAT, tc.VAR_SPEED_LAT,
             tc.VAR_SPEED)
#: The vType's id, and the flows' prefix.
TRAFFIC = "traffic"
ROUTES_HEADER = ('<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
                 'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">')


def _attribute(value: Any) -> str:
    """A vType attribute value as SUMO reads it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value) if isinstance(value, str) else repr(value)


def vtype_attributes(setting: LaneChangeSetting, extra: dict[str, Any]) -> dict[str, str]:
    """The traffic's vType attributes: the lane-change model, its parameters, the extras."""
    own = {"id": TRAFFIC, "laneChangeModel": setting.model}
    if setting.model == "SL2015":
        own |= {"maxSpeedLat": repr(float(setting.max_speed_lat)),
                "lcSigma": repr(float(setting.lc_sigma))}
    return own | {key: _attribute(value) for key, value in extra.items()}


def write_routes(path: Path, road: SumoRoad, setting: LaneChangeSetting,
                 network: SumoNetwork, end: float, prefill: int = 0) -> Path:
    """Write the traffic's vType and flows (see the module docstring).

    Args:
        path: The ``.rou.xml`` to write.
        road: The road and its traffic.
        setting: The lane-change setting.
        network: The built network (its edge chain).
        end: When the inflow stops [s].
        prefill: Vehicles also placed on the road at the start, spread along every edge in
            proportion to its length, each at a random free position (for a steady count
            from the first step; :mod:`behavior_id.benchmarks.sumo`).
    """
    attributes = " ".join(f"{k}={quoteattr(v)}" for k, v in
                          vtype_attributes(setting, road.vtype).items())
    lines = [ROUTES_HEADER, f"    <vType {attributes}/>",
             f'    <route id="{TRAFFIC}" edges="{" ".join(network.edges)}"/>',
             f'    <flow id="{TRAFFIC}" type="{TRAFFIC}" route="{TRAFFIC}" begin="0" '
             f'end="{end!r}" vehsPerHour="{float(road.flow)!r}" departLane="random" '
             f'departSpeed="max"/>']
    if prefill:
        lengths = np.diff(network.stations)
        counts = np.diff(np.round(np.concatenate([[0.0], np.cumsum(lengths)])
                                  * prefill / lengths.sum()).astype(int))
        for j, count in enumerate(counts.tolist()):
            if count:
                lines += [f'    <route id="prefill{j}" edges="{" ".join(network.edges[j:])}"/>',
                          f'    <flow id="prefill{j}" type="{TRAFFIC}" route="prefill{j}" '
                          f'begin="0" end="1" number="{count}" departLane="random" '
                          f'departPos="random_free" departSpeed="max"/>']
    path.write_text("\n".join([*lines, "</routes>"]) + "\n")
    return path


def sumo_options(setting: LaneChangeSetting, dt: float, seed: int) -> list[str]:
    """SUMO's command-line options for a lane-change setting, step length and seed."""
    options = ["--step-length", repr(float(dt)), "--seed", str(int(seed)),
               "--no-step-log", "true", "--no-warnings", "true",
               "--xml-validation.routes", "local", "--collision.action", "warn",
               "--time-to-teleport", "-1"]
    if setting.model == "SL2015":
        options += ["--lateral-resolution", repr(float(setting.lateral_resolution))]
    else:
        options += ["--lanechange.duration", repr(float(setting.duration))]
    return options


@dataclass
class SumoRun:
    """A running simulation (from :func:`running`).

    Attributes:
        network: The road network and its lane map.
        dt: Step length [s].
    """

    network: SumoNetwork
    dt: float

    @property
    def lanes(self) -> LaneMap:
        """The road's lane map."""
        return self.network.lanes


@contextmanager
def running(road: SumoRoad, setting: LaneChangeSetting, dt: float, seed: int, end: float,
            prefill: int = 0) -> Iterator[SumoRun]:
    """Build the road and run SUMO in this process (libsumo) until the block ends.

    The network and routes live in a temporary folder removed on exit; SUMO is closed on
    every exit.

    Args:
        road: The road and its traffic.
        setting: The lane-change setting (a SUMO model).
        dt: Step length [s].
        seed: SUMO's random seed.
        end: When the inflow stops [s].
        prefill: Vehicles placed along the road at the start (see :func:`write_routes`).

    Raises:
        ValueError: If netconvert or SUMO rejects the road, the traffic or an option; the
            one-line message quotes SUMO.
        RuntimeError: If a libsumo simulation is already running in this process.
    """
    import libsumo

    if setting.model not in ("SL2015", "LC2013"):
        raise ValueError(f"lane_change {setting.name!r}: SUMO needs model = \"SL2015\" or "
                         f"\"LC2013\"; got {setting.model!r}")
    if libsumo.isLoaded():
        raise RuntimeError("a libsumo simulation is already running in this process "
                           "(libsumo runs one at a time)")
    with tempfile.TemporaryDirectory(prefix="behavior_id_sumo_") as folder:
        network = build_network(road, folder)
        routes = write_routes(Path(folder) / "road.rou.xml", road, setting, network, end,
                              prefill)
        try:
            libsumo.start(["sumo", "--net-file", str(network.net_file), "--route-files",
                           str(routes), *sumo_options(setting, dt, seed)])
        except libsumo.TraCIException as error:
            libsumo.close()  # a failed start leaves libsumo marked as loaded
            message = " ".join(line.strip() for line in str(error).splitlines()
                               if line.strip())
            raise ValueError(f"SUMO rejects the traffic of lane_change {setting.name!r}: "
                             f"{message}") from error
        try:
            yield SumoRun(network, float(dt))
        finally:
            libsumo.close()


class VehicleReader:
    """Reads every vehicle on the road once per step, through subscriptions.

    Each vehicle is subscribed to ``variables`` at its departure and given a *slot*,
    ``0, 1, ...`` in order of departure (SUMO's departed list is deterministic).

    Args:
        variables: The vehicle variables to subscribe to (TraCI constants).
    """

    def __init__(self, variables: tuple[int, ...] = VARIABLES) -> None:
        self.variables = tuple(variables)
        self.slots: dict[str, int] = {}

    def results(self) -> tuple[list[str], np.ndarray, list[dict[int, Any]]]:
        """SUMO ids, slots ``(k,)`` and subscription results of the vehicles on the road."""
        import libsumo

        for vid in libsumo.simulation.getDepartedIDList():
            libsumo.vehicle.subscribe(vid, self.variables)
            self.slots[vid] = len(self.slots)
        results = libsumo.vehicle.getAllSubscriptionResults()
        ids = list(results)
        slots = np.fromiter((self.slots[v] for v in ids), dtype=np.int64, count=len(ids))
        return ids, slots, list(results.values())

    def read(self) -> tuple[list[str], np.ndarray, dict[str, np.ndarray]]:
        """The vehicles on the road after the last step, with :data:`VARIABLES`.

        Returns:
            SUMO ids, slots ``(k,)`` and arrays ``(k,)``: ``x``, ``y`` [m], ``lane``,
            ``pos_lat`` [m], ``speed_lat`` [m/s], ``speed`` [m/s].
        """
        ids, slots, results = self.results()
        table = np.array([(*r[tc.VAR_POSITION], r[tc.VAR_LANE_INDEX],
                           r[tc.VAR_LANEPOSITION_LAT], r[tc.VAR_SPEED_LAT], r[tc.VAR_SPEED])
                          for r in results], dtype=np.float64).reshape(len(ids), 6)
        return ids, slots, {"x": table[:, 0], "y": table[:, 1],
                            "lane": table[:, 2].astype(np.int64), "pos_lat": table[:, 3],
                            "speed_lat": table[:, 4], "speed": table[:, 5]}


def _states(ids: list[str], needed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SUMO's lane-change states (left, right) of the vehicles where ``needed``."""
    import libsumo

    left = np.full(len(ids), tc.LCA_UNKNOWN, dtype=np.int64)
    right = left.copy()
    for i in np.flatnonzero(needed).tolist():
        left[i] = libsumo.vehicle.getLaneChangeState(ids[i], 1)[0]
        right[i] = libsumo.vehicle.getLaneChangeState(ids[i], -1)[0]
    return left, right


def record_episode(scenario: Scenario, setting: LaneChangeSetting, seed: int
                   ) -> tuple[dict[str, np.ndarray], None, LaneMap]:
    """Run one SUMO episode and record every vehicle on the observed stretch.

    Args:
        scenario: A ``simulator = "sumo"`` scenario (its ``sumo`` road, ``dt``, ``steps``).
        setting: One of its lane-change settings.
        seed: SUMO's seed.

    Returns:
        Long-format arrays keyed by :data:`RECORD_FIELDS`, one row per step and vehicle whose
        road-frame ``x`` lies on the observed stretch, sorted by step then vehicle:
        ``step`` (``0 .. scenario.steps``), ``vehicle`` (stable ids ``0, 1, ...`` in order of
        first sight; ties in order of departure), ``x``, ``y`` (road frame), ``world_x``,
        ``world_y`` (ISO 8855 world = SUMO's frame), ``direction`` (+1), the lane truth
        ``lane``, ``target``, ``side``, ``target_offset`` (:mod:`behavior_id.adapters.sumo.intent`),
        ``speed`` [m/s] and ``crashed`` (SUMO reported the vehicle in a collision at that step); no
        ego (``None``); and the road's lane map.

    Raises:
        ValueError: As :func:`running`, or if the scenario is not a SUMO scenario.
    """
    import libsumo

    road = scenario.sumo
    if road is None:
        raise ValueError(f"scenario {scenario.scenario!r} has no [sumo] road")
    dt, steps = scenario.dt, scenario.steps
    warmup_steps = round(road.warmup / dt)
    first, last = road.observed
    chunks: dict[str, list[np.ndarray]] = {name: [] for name in RECORD_FIELDS}
    ids_of: dict[str, int] = {}
    end = road.warmup + (steps + 1) * dt
    with running(road, setting, dt, seed, end) as run:
        lanes = run.lanes
        widths = np.array([lane.width[0] for lane in lanes.lanes])
        intent = LaneChangeIntent(len(lanes.lanes), widths)
        reader = VehicleReader()
        for k in range(-warmup_steps, steps + 1):
            libsumo.simulationStep()
            names, slots, v = reader.read()
            left, right = _states(names, intent.needs_state(slots, v["speed_lat"]))
            target, side, offset = intent.step(slots, v["lane"], v["pos_lat"], v["speed_lat"],
                                               left, right)
            if k < 0:
                continue
            world = np.column_stack([v["x"], v["y"]])
            road_xy = lanes.to_road(world)
            seen = np.flatnonzero((road_xy[:, 0] >= first) & (road_xy[:, 0] <= last))
            for i in seen[np.argsort(slots[seen], kind="stable")].tolist():
                ids_of.setdefault(names[i], len(ids_of))
            vehicle = np.fromiter((ids_of[names[i]] for i in seen.tolist()), dtype=np.int64,
                                  count=len(seen))
            order = seen[np.argsort(vehicle, kind="stable")]
            crashed = set(libsumo.simulation.getCollidingVehiclesIDList())
            columns = {"step": np.full(len(order), k, dtype=np.int64),
                       "vehicle": np.sort(vehicle), "x": road_xy[order, 0],
                       "y": road_xy[order, 1], "world_x": world[order, 0],
                       "world_y": world[order, 1],
                       "direction": np.ones(len(order), dtype=np.int64),
                       "lane": v["lane"][order], "target": target[order], "side": side[order],
                       "target_offset": offset[order], "speed": v["speed"][order],
                       "crashed": np.array([names[i] in crashed for i in order.tolist()],
                                           dtype=bool)}
            for name, column in columns.items():
                chunks[name].append(column)
    rows = {name: np.concatenate(parts) for name, parts in chunks.items()}
    return rows, None, lanes
