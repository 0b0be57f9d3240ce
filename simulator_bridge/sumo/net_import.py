"""Read a SUMO network (``.net.xml``) with ``sumolib`` into
:class:`infrastructure.roads.graph.RawNet`.

Only the reading lives here (sumolib is the SUMO project's own reader, PyPI ``sumolib``); the
conversion to the designer's model is the pure :func:`infrastructure.roads.graph.road_graph`. What
is read:
every normal edge with its lanes that allow passenger cars (index 0 = rightmost), every
connection between two such lanes with its chain of internal lanes (``via``, followed through
internal junctions) and, from the junction's ``request`` rows, the link's ``foes`` (the links
it conflicts with) and ``response`` (the links it must yield to).
"""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from infrastructure.roads.graph import RawEdge, RawLane, RawLink, RawNet


class SumoImportError(ValueError):
    """The file is missing, not XML or not a SUMO network: one line naming the file."""


def _check_file(path: Path) -> None:
    if not path.is_file():
        raise SumoImportError(f"--net {path}: no such file")
    opener = gzip.open if path.suffix == ".gz" else open  # SUMO reads .net.xml.gz too
    try:
        with opener(path, "rb") as fh:
            elem = next(ET.iterparse(fh, events=("start",)))[1]
    except ET.ParseError as err:
        raise SumoImportError(f"--net {path}: not XML ({err})") from None
    except UnicodeDecodeError as err:
        raise SumoImportError(f"--net {path}: not XML ({err.reason})") from None
    except (OSError, EOFError, StopIteration) as err:
        raise SumoImportError(f"--net {path}: not XML ({err or 'empty'})") from None
    if elem.tag != "net":
        raise SumoImportError(
            f"--net {path}: not a SUMO network (root element <{elem.tag}>, expected <net>)"
        )


def _lane(lane: Any) -> RawLane:
    return RawLane(
        lane.getID(),
        float(lane.getLength()),
        float(lane.getSpeed()),
        tuple((float(x), float(y)) for x, y in lane.getShape()),
    )


def _via_chain(net: Any, via_id: str) -> tuple[RawLane, ...]:
    """The internal lanes from ``via_id`` to the next normal lane (split at internal
    junctions: ``:C_5_0`` then ``:C_12_0``)."""
    out: list[RawLane] = []
    seen: set[str] = set()
    while via_id and via_id not in seen:
        seen.add(via_id)
        try:
            lane = net.getLane(via_id)
        except KeyError:
            break
        out.append(_lane(lane))
        nxt = [c.getViaLaneID() for c in lane.getOutgoing() if c.getViaLaneID()]
        via_id = nxt[0] if nxt else ""
    return tuple(out)


def read_sumo_net(path: str | Path) -> RawNet:
    """The edges, links and junction logic of a SUMO network file (see the module docstring).
    Raises :class:`SumoImportError` with one line for a bad file."""
    import sumolib  # PyPI sumolib; only this module needs it

    p = Path(path)
    _check_file(p)
    try:
        net = sumolib.net.readNet(str(p), withInternal=True)
    except Exception as err:  # sumolib raises whatever its SAX handler meets
        raise SumoImportError(f"--net {p}: not a readable SUMO network ({err})") from None
    edges: list[RawEdge] = []
    car_lanes: dict[str, list[Any]] = {}
    for e in net.getEdges(withInternal=False):
        if e.getFunction():
            continue
        lanes = [ln for ln in e.getLanes() if ln.allows("passenger")]
        if not lanes:
            continue
        car_lanes[e.getID()] = lanes
        edges.append(
            RawEdge(
                e.getID(), e.getFromNode().getID(), e.getToNode().getID(),
                tuple(_lane(ln) for ln in lanes),
            )
        )
    links: list[RawLink] = []
    for eid, lanes in car_lanes.items():
        for pos, lane in enumerate(lanes):
            for c in lane.getOutgoing():
                to_edge = c.getTo()
                if to_edge.getID() not in car_lanes or not c.getViaLaneID():
                    continue
                node = c.getJunction()
                idx = node.getLinkIndex(c)
                if idx < 0:
                    continue
                foes_bits = node._foes.get(idx, "")  # sumolib keeps the request rows here
                resp_bits = node._prohibits.get(idx, "")
                to_lanes = car_lanes[to_edge.getID()]
                to_pos = next(
                    (k for k, ln in enumerate(to_lanes) if ln.getID() == c.getToLane().getID()),
                    -1,
                )
                if to_pos < 0:
                    continue
                links.append(
                    RawLink(
                        node.getID(), idx, eid, pos, to_edge.getID(), to_pos,
                        str(c.getDirection()), _via_chain(net, c.getViaLaneID()),
                        _bits(foes_bits), _bits(resp_bits),
                    )
                )
    return RawNet(str(p), tuple(edges), tuple(links))


def _bits(row: str) -> frozenset[int]:
    """Indices set in a request row (SUMO writes link 0 as the rightmost character)."""
    return frozenset(i for i, ch in enumerate(reversed(row)) if ch == "1")


__all__ = ["SumoImportError", "read_sumo_net"]
