"""MAPEM (ETSI TS 103 301) of one intersection of the design: geometry, lanes, connections and
signal groups, placed on the Earth at a reference position.

Placement
---------
The grid frame of :mod:`agent.design.network` (x east, y north, metres; intersection ``I00`` at the
origin) is laid on the WGS84 ellipsoid at :attr:`MapemGeometry.ref_lat_deg` /
:attr:`~MapemGeometry.ref_lon_deg` (the position of the grid origin). The scenario has no
geographic field, so the default is :data:`DEFAULT_REF_LAT_DEG`, :data:`DEFAULT_REF_LON_DEG`
(48.0 N, 11.0 E, an arbitrary point; give your own with ``kv2x spat-export --ref-lat-deg
--ref-lon-deg``). An intersection's ``refPoint`` is its centre, converted with the local
tangent-plane approximation at the reference latitude ``phi0``:
``lat = lat0 + y / M(phi0)``, ``lon = lon0 + x / (N(phi0) cos phi0)`` (radians), with the
meridian radius ``M = a (1 - e^2) / (1 - e^2 sin^2 phi0)^1.5`` and the prime-vertical radius
``N = a / (1 - e^2 sin^2 phi0)^0.5`` of WGS84; errors are far below a centimetre over a few
kilometres. ``Latitude``/``Longitude`` are in 1e-7 degree.

Lanes (one-way single-lane roads, so four lanes per intersection)
----------------------------------------------------------------
==========  ========================  ===========  ===========================================
laneID      segment                   approach     nodes (cm, x east / y north)
==========  ========================  ===========  ===========================================
1           horizontal approach       ingress 1    stop line, then upstream to the segment start
2           vertical approach         ingress 2    stop line, then upstream to the segment start
3           horizontal exit           egress 3     box edge, then downstream to the segment end
4           vertical exit             egress 4     box edge, then downstream to the segment end
==========  ========================  ===========  ===========================================

The first node is the offset from ``refPoint``, each later one the offset from the node before
it, in the smallest ``node-XY`` form that holds it (``Node-XY-20b`` .. ``Node-XY-32b``; a leg
longer than 327.67 m is cut into equal pieces). Every movement of the intersection is a
``Connection`` of its ingress lane to the egress lane it leads to (``maneuverStraightAllowed``
or ``maneuverRightAllowed``), carrying the signal group of its approach as in the SPaT
(:func:`infrastructure.spat.plan.signal_specs`), so a SPATEM's ``signalGroup`` names these lanes.

Pure conversion: no zenoh, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

from pydantic import BaseModel, ConfigDict, Field

from agent.design.network import Intersection, MovementKind, Network, Segment
from infrastructure.spat.etsi_its import (
    MESSAGE_ID_MAPEM,
    EtsiEncodeError,
    decode_uper,
    encode_uper,
    header,
    its_modules,
)
from infrastructure.spat.windows import IntersectionSignalSpec

__all__ = [
    "DEFAULT_REF_LAT_DEG",
    "DEFAULT_REF_LON_DEG",
    "LANE_EGRESS_H",
    "LANE_EGRESS_V",
    "LANE_INGRESS_H",
    "LANE_INGRESS_V",
    "MapemGeometry",
    "decode_mapem",
    "encode_mapem",
    "latlon_of_xy",
    "mapem_for_design",
    "mapem_value",
]

DEFAULT_REF_LAT_DEG: Final = 48.0
"""Latitude of the grid origin when none is given [deg] (arbitrary)."""
DEFAULT_REF_LON_DEG: Final = 11.0
"""Longitude of the grid origin when none is given [deg] (arbitrary)."""
WGS84_A_M: Final = 6_378_137.0
"""WGS84 semi-major axis [m]."""
WGS84_E2: Final = 6.694379990141317e-3
"""WGS84 first eccentricity squared."""
LANE_INGRESS_H, LANE_INGRESS_V, LANE_EGRESS_H, LANE_EGRESS_V = 1, 2, 3, 4
_NODE_FORMS: Final = (
    ("node-XY1", 511),
    ("node-XY2", 1023),
    ("node-XY3", 2047),
    ("node-XY4", 4095),
    ("node-XY5", 8191),
    ("node-XY6", 32767),
)
"""``NodeOffsetPointXY`` alternatives and the largest |x|, |y| each holds [cm]."""
_MAX_NODE_CM: Final = 32767
_SPEED_UNIT_MPS: Final = 0.02
"""``Velocity`` unit [m/s]."""


class MapemGeometry(BaseModel):
    """Where and how the design is drawn in a MAPEM."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    ref_lat_deg: float = Field(default=DEFAULT_REF_LAT_DEG, ge=-89.0, le=89.0)
    """Latitude of the grid origin (intersection ``I00``'s centre) [deg]."""
    ref_lon_deg: float = Field(default=DEFAULT_REF_LON_DEG, ge=-180.0, lt=180.0)
    """Longitude of the grid origin [deg]."""
    lane_width_m: float = Field(default=3.5, gt=0.0, le=327.67)
    """``laneWidth`` of every lane [m] (the design has single lanes of unspecified width)."""
    speed_limit_mps: float | None = Field(default=None, ge=0.0, le=163.82)
    """``vehicleMaxSpeed`` of the intersection [m/s]; omitted when ``None``."""


def latlon_of_xy(geo: MapemGeometry, x_m: float, y_m: float) -> tuple[float, float]:
    """``(lat, lon)`` [deg] of grid point ``(x_m, y_m)`` (local tangent plane, module doc)."""
    phi0 = math.radians(geo.ref_lat_deg)
    w = 1.0 - WGS84_E2 * math.sin(phi0) ** 2
    m_radius = WGS84_A_M * (1.0 - WGS84_E2) / w**1.5
    n_radius = WGS84_A_M / math.sqrt(w)
    lat = geo.ref_lat_deg + math.degrees(y_m / m_radius)
    lon = geo.ref_lon_deg + math.degrees(x_m / (n_radius * math.cos(phi0)))
    return lat, lon


def _cm(x_m: float) -> int:
    return int(round(x_m * 100.0))


def _node(dx_cm: int, dy_cm: int) -> dict[str, Any]:
    for form, limit in _NODE_FORMS:
        if abs(dx_cm) <= limit and abs(dy_cm) <= limit:
            return {"delta": (form, {"x": dx_cm, "y": dy_cm})}
    raise EtsiEncodeError(f"node offset ({dx_cm}, {dy_cm}) cm exceeds {_MAX_NODE_CM} cm")


def _nodes(
    centre: tuple[float, float], first: tuple[float, float], last: tuple[float, float]
) -> list[dict[str, Any]]:
    """Node list from ``first`` (offset to ``centre``) to ``last``, legs cut to fit [m]."""
    fx, fy = _cm(first[0] - centre[0]), _cm(first[1] - centre[1])
    if max(abs(fx), abs(fy)) > _MAX_NODE_CM:
        raise EtsiEncodeError(
            f"first node ({fx}, {fy}) cm from refPoint exceeds {_MAX_NODE_CM} cm"
        )
    out = [_node(fx, fy)]
    span = max(abs(last[0] - first[0]), abs(last[1] - first[1])) * 100.0
    pieces = max(1, math.ceil(span / _MAX_NODE_CM))
    prev = (fx, fy)
    for k in range(1, pieces + 1):
        # cumulative positions rounded once, so the pieces add up to the leg exactly
        px = _cm(first[0] + (last[0] - first[0]) * k / pieces - centre[0])
        py = _cm(first[1] + (last[1] - first[1]) * k / pieces - centre[1])
        out.append(_node(px - prev[0], py - prev[1]))
        prev = (px, py)
    if len(out) > 63:
        raise EtsiEncodeError(f"lane needs {len(out)} nodes, NodeSetXY allows 63")
    return out


def _lane_attributes(ingress: bool) -> dict[str, Any]:
    return {
        "directionalUse": (0b10 if ingress else 0b01, 2),  # ingressPath | egressPath
        "sharedWith": (0, 10),
        "laneType": ("vehicle", (0, 8)),
    }


_MANEUVER_STRAIGHT: Final = (1 << 11, 12)
_MANEUVER_RIGHT: Final = (1 << 9, 12)


def _group_of(spec: IntersectionSignalSpec, seg: Segment) -> int:
    for g in spec.signal_groups:
        if g.approach == seg.id:
            return g.signal_group_id
    raise EtsiEncodeError(
        f"{spec.intersection_id}: no signal group for approach {seg.id!r} "
        f"(groups: {[(g.signal_group_id, g.approach) for g in spec.signal_groups]})"
    )


def _lanes(net: Network, inter: Intersection, spec: IntersectionSignalSpec) -> list[dict]:
    lane_of = {
        inter.approach_h: LANE_INGRESS_H,
        inter.approach_v: LANE_INGRESS_V,
        inter.exit_h: LANE_EGRESS_H,
        inter.exit_v: LANE_EGRESS_V,
    }
    lanes = []
    for seg_idx, lane_id in ((inter.approach_h, LANE_INGRESS_H), (inter.approach_v,
                                                                  LANE_INGRESS_V)):
        seg = net.segments[seg_idx]
        connections = []
        maneuvers = 0
        for m_idx in inter.movements:
            mv = net.movements[m_idx]
            if mv.from_segment != seg_idx:
                continue
            man = _MANEUVER_STRAIGHT if mv.kind == MovementKind.STRAIGHT else _MANEUVER_RIGHT
            maneuvers |= man[0]
            connections.append(
                {
                    "connectingLane": {"lane": lane_of[mv.to_segment], "maneuver": man},
                    "signalGroup": _group_of(spec, seg),
                }
            )
        lanes.append(
            {
                "laneID": lane_id,
                "name": seg.id,
                "ingressApproach": lane_id,
                "laneAttributes": _lane_attributes(True),
                "maneuvers": (maneuvers, 12),
                "nodeList": ("nodes", _nodes(inter.center_xy, seg.stop_xy, seg.start_xy)),
                "connectsTo": connections,
            }
        )
    for seg_idx, lane_id in ((inter.exit_h, LANE_EGRESS_H), (inter.exit_v, LANE_EGRESS_V)):
        seg = net.segments[seg_idx]
        lanes.append(
            {
                "laneID": lane_id,
                "name": seg.id,
                "egressApproach": lane_id,
                "laneAttributes": _lane_attributes(False),
                "nodeList": ("nodes", _nodes(inter.center_xy, seg.start_xy, seg.stop_xy)),
            }
        )
    return lanes


def mapem_value(
    net: Network,
    spec: IntersectionSignalSpec,
    geo: MapemGeometry,
    *,
    station_id: int,
    revision: int = 0,
) -> dict[str, Any]:
    """The MAPEM of the intersection ``spec.intersection_id`` as a pycrate value."""
    if not 0 <= revision <= 127:
        raise EtsiEncodeError(f"revision={revision} outside 0..127 (MsgCount)")
    by_id = {i.id: i for i in net.intersections}
    inter = by_id.get(spec.intersection_id)
    if inter is None:
        raise EtsiEncodeError(
            f"intersection {spec.intersection_id!r} not in the network ({sorted(by_id)})"
        )
    lat, lon = latlon_of_xy(geo, *inter.center_xy)
    ref: dict[str, int] = {"id": spec.j2735_id}
    if spec.region is not None:
        ref = {"region": spec.region, "id": spec.j2735_id}
    geometry: dict[str, Any] = {
        "name": inter.id,
        "id": ref,
        "revision": revision,
        "refPoint": {"lat": int(round(lat * 1e7)), "long": int(round(lon * 1e7))},
        "laneWidth": _cm(geo.lane_width_m),
    }
    if geo.speed_limit_mps is not None:
        geometry["speedLimits"] = [
            {"type": "vehicleMaxSpeed", "speed": int(round(geo.speed_limit_mps / _SPEED_UNIT_MPS))}
        ]
    geometry["laneSet"] = _lanes(net, inter, spec)
    return {
        "header": header(MESSAGE_ID_MAPEM, station_id),
        "map": {
            "msgIssueRevision": revision,
            "layerType": "intersectionData",
            "intersections": [geometry],
        },
    }


def _pdu() -> Any:
    return its_modules().MAPEM_PDU_Descriptions.MAPEM


def encode_mapem(
    net: Network,
    spec: IntersectionSignalSpec,
    geo: MapemGeometry,
    *,
    station_id: int,
    revision: int = 0,
) -> bytes:
    """UPER bytes of :func:`mapem_value` (raises :class:`EtsiEncodeError`)."""
    value = mapem_value(net, spec, geo, station_id=station_id, revision=revision)
    return encode_uper(_pdu, "MAPEM", value)


def decode_mapem(data: bytes) -> dict[str, Any]:
    """The decoded MAPEM value (pycrate form, ASN.1 component names); bad input raises
    :class:`~infrastructure.spat.etsi_its.EtsiDecodeError` naming what failed."""
    value: dict[str, Any] = decode_uper(_pdu, "MAPEM", data, MESSAGE_ID_MAPEM)
    return value


def mapem_for_design(
    net: Network,
    specs: Sequence[IntersectionSignalSpec],
    geo: MapemGeometry,
) -> dict[str, bytes]:
    """One MAPEM per intersection, keyed by intersection id; station id = J2735 id."""
    return {
        s.intersection_id: encode_mapem(net, s, geo, station_id=s.j2735_id) for s in specs
    }
