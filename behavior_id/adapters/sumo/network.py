"""A SUMO road network built at run time from a :class:`SumoRoad`, and its lane map.

**The network.** :func:`build_network` writes SUMO's plain-XML nodes and edges (``.nod.xml``,
``.edg.xml``) into a folder and runs ``netconvert`` on them (found by
``sumolib.checkBinary``); nothing it makes is kept. The road's polyline ``points`` is the
centre line of lane 0, SUMO's rightmost lane. It is cut into a chain of edges of at most
:data:`EDGE_LENGTH` (SUMO's lane changers look for leaders and followers along a whole edge,
so one edge of tens of kilometres makes a step cost grow with the square of the vehicles on
it: on a 40 km road with 1000 vehicles, 500 m edges made SL2015 eight times faster than one
edge). The cuts lie inside the polyline's straight segments, at least :data:`CUT_CLEARANCE`
from its vertices, so that every junction between two edges is a straight continuation of the
same lanes with no area of its own; the network has no internal links (a vehicle moves from
the end of one edge to the start of the next, which is the same point). Each edge's ``shape``
is lane 0's line offset to the left by ``(lanes - 1) / 2`` lane widths along the miter normals
of :class:`~behavior_id.core.roads.reference_path.ReferencePath` (``spreadType="center"``: SUMO lays
the lanes symmetrically about it), so that SUMO's lane 0 comes back on ``points`` and lane
``k`` at ``k`` lane widths to its left, along bends too. ``--offset.disable-normalization``
keeps the given coordinates (netconvert would otherwise move the network to the origin) and
``--precision 6`` writes them to the micrometre.

**The lane map** (:func:`lane_map`), read with ``sumolib.net.readNet``: the reference is the
shape of lane 0 of the edge chain, joined end to end (SUMO's lane 0 is the rightmost; lane
indices grow to the left, as the road frame's ``y``); each lane index is one
:class:`~behavior_id.core.roads.lane_map.Lane` (id = SUMO's lane index) whose centre is its shapes'
offset ``d`` in that frame, and whose width is SUMO's. A lane whose ``d`` varies by no more
than :data:`SHAPE_TOLERANCE` (SUMO's rounding of the shapes) is parallel to the reference and
keeps one station, at the median ``d``; on a straight road along +x from the origin the road
frame is then the world frame exactly.

Verified (``tests/test_sumo.py``): on a straight 4-lane road the lane centres are 0, 3.5, 7
and 10.5 m exactly and the road frame is the world frame bit for bit; on a road that runs
500 m straight, then bends by 0.6 rad on a 1 km radius, lane 0's shape lies on ``points`` to
within a micrometre and the other lanes' centres are constant at ``k`` widths to within
0.2 micrometres, and SUMO's own lateral offset of every vehicle from its target lane agrees
with the road frame to within a micrometre.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import numpy as np

from behavior_id.core.roads.lane_map import Lane, LaneMap
from behavior_id.core.roads.reference_path import ReferencePath

if TYPE_CHECKING:  # the adapters take the scenario's types without importing the studies
    from behavior_id.config.scenario import SumoRoad

#: Longest edge of the chain [m] (see the module docstring).
EDGE_LENGTH = 500.0
#: Least distance of a cut between two edges from a vertex of the polyline [m].
CUT_CLEARANCE = 1.0
#: Spread of a lane's projected offset [m] below which it is parallel to the reference.
SHAPE_TOLERANCE = 1e-3
#: Largest gap between the end of one edge's lane and the start of the next [m].
JOIN_TOLERANCE = 1e-3
#: netconvert's options besides the files.
NETCONVERT_OPTIONS = ("--offset.disable-normalization", "true", "--no-internal-links", "true",
                      "--no-turnarounds", "true", "--geometry.remove", "false",
                      "--precision", "6", "--no-warnings", "true")


@dataclass(frozen=True)
class SumoNetwork:
    """A built network.

    Attributes:
        net_file: The ``.net.xml`` netconvert wrote.
        edges: The edge chain in driving order (a vehicle's route).
        stations: Where each edge begins along lane 0, and the road's end ``(edges + 1,)``
            [m].
        lanes: The road's lane map.
    """

    net_file: Path
    edges: tuple[str, ...]
    stations: np.ndarray
    lanes: LaneMap


def _number(value: float) -> str:
    """A coordinate as SUMO reads it: the shortest repr of a Python float."""
    return repr(float(value))


def _cuts(reference: ReferencePath) -> np.ndarray:
    """Stations ``(m + 1,)`` [m] where the edges begin and end (first 0, last the length).

    ``m = ceil(length / EDGE_LENGTH)`` edges of equal length; a cut within
    :data:`CUT_CLEARANCE` of an interior vertex moves to the middle of the segment it is in.
    """
    total = reference.total_length
    count = max(1, int(np.ceil(total / EDGE_LENGTH - 1e-9)))
    cuts = np.linspace(0.0, total, count + 1)
    inner = reference.s[1:-1]
    for j in range(1, count):
        if inner.size and np.min(np.abs(inner - cuts[j])) < CUT_CLEARANCE:
            seg = int(np.clip(np.searchsorted(reference.s, cuts[j], side="right") - 1, 0,
                              reference.n_segments - 1))
            cuts[j] = 0.5 * (reference.s[seg] + reference.s[seg + 1])
    return np.unique(cuts)


def write_plain_xml(road: SumoRoad, folder: Path
                    ) -> tuple[Path, Path, tuple[str, ...], np.ndarray]:
    """Write the road's nodes and edges as SUMO plain XML (see the module docstring).

    Returns:
        The ``.nod.xml`` and ``.edg.xml`` files, the edge ids in driving order and the
        stations along lane 0 where they begin, with the road's end.
    """
    reference = ReferencePath(np.asarray(road.points, dtype=np.float64))
    offset = 0.5 * (road.lanes - 1) * road.lane_width  # road centre, left of lane 0
    cuts = _cuts(reference)
    ends = reference.point(cuts, np.full(len(cuts), offset))
    nodes = []
    for j, (x, y) in enumerate(ends.tolist()):
        kind = "dead_end" if j in (0, len(cuts) - 1) else "priority"
        nodes.append(f'    <node id="n{j}" x="{_number(x)}" y="{_number(y)}" type="{kind}"/>')
    edges, ids = [], []
    for j in range(len(cuts) - 1):
        inside = reference.s[(reference.s > cuts[j]) & (reference.s < cuts[j + 1])]
        stations = np.concatenate([[cuts[j]], inside, [cuts[j + 1]]])
        shape = reference.point(stations, np.full(len(stations), offset))
        shape[0], shape[-1] = ends[j], ends[j + 1]
        text = " ".join(f"{_number(x)},{_number(y)}" for x, y in shape.tolist())
        ids.append(f"e{j}")
        edges.append(f'    <edge id="e{j}" from="n{j}" to="n{j + 1}" numLanes="{road.lanes}" '
                     f'speed="{_number(road.speed_limit)}" width="{_number(road.lane_width)}" '
                     f'spreadType="center" shape={quoteattr(text)}/>')
    folder.mkdir(parents=True, exist_ok=True)
    nod, edg = folder / "road.nod.xml", folder / "road.edg.xml"
    nod.write_text("<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    edg.write_text("<edges>\n" + "\n".join(edges) + "\n</edges>\n")
    return nod, edg, tuple(ids), cuts


def sumo_environment() -> dict[str, str]:
    """The environment for SUMO's programs: ``SUMO_HOME`` set (to the eclipse-sumo wheel)."""
    env = dict(os.environ)
    if not env.get("SUMO_HOME"):
        import sumo

        env["SUMO_HOME"] = sumo.SUMO_HOME
    return env


def build_network(road: SumoRoad, folder: str | Path) -> SumoNetwork:
    """Write the road's plain XML into ``folder``, run netconvert, and read the lane map.

    Raises:
        ValueError: If netconvert rejects the road; the one-line message quotes netconvert.
    """
    import sumolib

    folder = Path(folder)
    nod, edg, ids, cuts = write_plain_xml(road, folder)
    net = folder / "road.net.xml"
    done = subprocess.run([sumolib.checkBinary("netconvert"), "--node-files", str(nod),
                           "--edge-files", str(edg), "--output-file", str(net),
                           *NETCONVERT_OPTIONS], capture_output=True, text=True,
                          env=sumo_environment(), check=False)
    if done.returncode != 0 or not net.is_file():
        errors = [line.strip() for line in done.stderr.splitlines() if line.strip()]
        raise ValueError(f"netconvert rejects the road: {' '.join(errors[:3]) or 'no output'}")
    return SumoNetwork(net, ids, cuts, lane_map(net, ids))


def lane_map(net_file: str | Path, edges: tuple[str, ...], name: str = "sumo") -> LaneMap:
    """The lane map of an edge chain of a SUMO network (see the module docstring).

    Args:
        net_file: The ``.net.xml``.
        edges: The chain's edge ids in driving order; every edge has the same lanes.
        name: What the map is, for messages.

    Raises:
        ValueError: If the edges' lane counts differ or their lanes do not join.
    """
    import sumolib

    net = sumolib.net.readNet(str(net_file))
    chain = [net.getEdge(edge_id) for edge_id in edges]
    counts = {len(edge.getLanes()) for edge in chain}
    if len(counts) != 1:
        raise ValueError(f"lane map {name!r}: the edges {edges} have different lane counts "
                         f"{sorted(counts)}")

    def joined(index: int) -> np.ndarray:
        parts = [np.asarray(edge.getLanes()[index].getShape(), dtype=np.float64)
                 for edge in chain]
        line = [parts[0]]
        for part in parts[1:]:
            gap = float(np.hypot(*(part[0] - line[-1][-1])))
            if gap > JOIN_TOLERANCE:
                raise ValueError(f"lane map {name!r}: lane {index} jumps {gap:.3g} m between "
                                 f"two edges")
            line.append(part[1:])
        return np.concatenate(line)

    reference = ReferencePath(joined(0))
    lanes = []
    for index in range(counts.pop()):
        s, d = reference.project(joined(index))
        width = float(chain[0].getLanes()[index].getWidth())
        if np.ptp(d) <= SHAPE_TOLERANCE:  # parallel to the reference
            s, d = np.zeros(1), np.array([float(np.median(d))])
        else:
            order = np.argsort(s, kind="stable")
            s, d = s[order], d[order]
            keep = np.concatenate([[True], np.diff(s) > 1e-9])
            s, d = s[keep], d[keep]
        lanes.append(Lane(index, s, d, np.full(len(s), width)))
    return LaneMap(reference, lanes, name)
