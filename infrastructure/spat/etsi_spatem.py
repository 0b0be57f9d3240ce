"""SPATEM (ETSI TS 103 301) from and to the broadcaster's SPaT
(:class:`agent.wire.spat_model.SpatMessage`).

The conversion is lossless both ways: every field of
:class:`~agent.wire.spat_model.SpatMessage` except
``schema_version`` (ours, not in the standard) has its namesake in the ``SPAT`` of DSRC
(the table in :mod:`agent.wire.spat_model`), already in the standard's units: TimeMarks in tenths
of a second of the UTC hour (``minEndTime``, ``likelyTime``, ...), ``moy`` in minutes of the
year, ``timeStamp`` in milliseconds of the minute. Status flags become the 16-bit
``IntersectionStatusObject`` whose first (most significant) bit is ``manualControlIsEnabled``.

``decode_spatem(encode_spatem(msg, station_id=s)) == (s, msg)`` for every message the
broadcaster builds. Fields of the standard that we do not model (``enabledLanes``,
``maneuverAssistList``, ``speeds``, ``regional``) are refused when decoding, with the field
named. Pure conversion: no zenoh, no I/O.
"""

from __future__ import annotations

from typing import Any, Final

from pydantic import ValidationError

from agent.wire.spat_model import (
    STATUS_BIT_INDEX,
    IntersectionReferenceId,
    IntersectionState,
    IntersectionStatusFlag,
    MovementEvent,
    MovementPhaseState,
    MovementState,
    SpatMessage,
    TimeChangeDetails,
)
from infrastructure.spat.etsi_its import (
    MESSAGE_ID_SPATEM,
    EtsiDecodeError,
    EtsiEncodeError,
    decode_uper,
    encode_uper,
    header,
    its_modules,
)

__all__ = ["decode_spatem", "encode_spatem", "spatem_value", "spat_from_value"]

STATUS_BITS: Final = 16
"""Length of ``IntersectionStatusObject`` [bits]."""
NAME_MAX_CHARS: Final = 63
"""``DescriptiveName`` is an IA5String of 1..63 characters."""
MAX_INTERSECTIONS: Final = 32
MAX_MOVEMENTS: Final = 255
MAX_EVENTS: Final = 16

_TIMING_FIELDS: Final = (
    ("start_time", "startTime"),
    ("min_end_time", "minEndTime"),
    ("max_end_time", "maxEndTime"),
    ("likely_time", "likelyTime"),
    ("confidence", "confidence"),
    ("next_time", "nextTime"),
)
"""(our field, ASN.1 component) of ``TimeChangeDetails``, in ASN.1 order."""


def _pdu() -> Any:
    return its_modules().SPATEM_PDU_Descriptions.SPATEM


def status_value(flags: frozenset[IntersectionStatusFlag]) -> tuple[int, int]:
    """pycrate BIT STRING value ``(uint, 16)`` of the flags (named bit 0 = the MSB)."""
    bits = 0
    for flag in flags:
        bits |= 1 << (STATUS_BITS - 1 - STATUS_BIT_INDEX[flag])
    return bits, STATUS_BITS


def flags_from_status(value: tuple[int, int]) -> frozenset[IntersectionStatusFlag]:
    """Inverse of :func:`status_value`."""
    bits, length = value
    if length != STATUS_BITS:
        raise EtsiDecodeError(f"SPATEM: status has {length} bits, expected {STATUS_BITS}")
    return frozenset(
        f for f, i in STATUS_BIT_INDEX.items() if bits >> (STATUS_BITS - 1 - i) & 1
    )


def _name(path: str, name: str) -> str:
    if not 1 <= len(name) <= NAME_MAX_CHARS or not name.isascii():
        raise EtsiEncodeError(
            f"{path}={name!r}: a DescriptiveName is 1..{NAME_MAX_CHARS} ASCII characters"
        )
    return name


def _optional_name(path: str, component: str, name: str | None) -> dict[str, Any]:
    """The OPTIONAL DescriptiveName ``component`` of the value at ``path``: ``{}`` if absent."""
    return {} if name is None else {component: _name(f"{path}.{component}", name)}


def _count(path: str, n: int, limit: int) -> None:
    if n > limit:
        raise EtsiEncodeError(f"{path} has {n} entries, the standard allows at most {limit}")


def _timing(t: TimeChangeDetails) -> dict[str, int]:
    out = {}
    for ours, theirs in _TIMING_FIELDS:
        v = getattr(t, ours)
        if v is not None:
            out[theirs] = v
    return out


def _movement(path: str, ms: MovementState) -> dict[str, Any]:
    _count(f"{path}.state-time-speed", len(ms.state_time_speed), MAX_EVENTS)
    out = _optional_name(path, "movementName", ms.movement_name)
    out["signalGroup"] = ms.signal_group
    events = []
    for ev in ms.state_time_speed:
        e: dict[str, Any] = {"eventState": ev.event_state.value}
        if ev.timing is not None:
            e["timing"] = _timing(ev.timing)
        events.append(e)
    out["state-time-speed"] = events
    return out


def _intersection(path: str, ist: IntersectionState) -> dict[str, Any]:
    _count(f"{path}.states", len(ist.states), MAX_MOVEMENTS)
    out = _optional_name(path, "name", ist.name)
    ref: dict[str, int] = {"id": ist.id.id}
    if ist.id.region is not None:
        ref = {"region": ist.id.region, "id": ist.id.id}
    out["id"] = ref
    out["revision"] = ist.revision
    out["status"] = status_value(ist.status)
    if ist.moy is not None:
        out["moy"] = ist.moy
    if ist.time_stamp is not None:
        out["timeStamp"] = ist.time_stamp
    out["states"] = [_movement(f"{path}.states[{k}]", ms) for k, ms in enumerate(ist.states)]
    return out


def spatem_value(msg: SpatMessage, *, station_id: int) -> dict[str, Any]:
    """The SPATEM as a pycrate value (ASN.1 component names) for ``msg`` from ``station_id``."""
    _count("spat.intersections", len(msg.intersections), MAX_INTERSECTIONS)
    spat: dict[str, Any] = {}
    if msg.moy is not None:
        spat["timeStamp"] = msg.moy
    spat.update(_optional_name("spat", "name", msg.name))
    spat["intersections"] = [
        _intersection(f"spat.intersections[{k}]", ist) for k, ist in enumerate(msg.intersections)
    ]
    return {"header": header(MESSAGE_ID_SPATEM, station_id), "spat": spat}


def encode_spatem(msg: SpatMessage, *, station_id: int) -> bytes:
    """UPER bytes of the SPATEM of ``msg`` (raises :class:`EtsiEncodeError`)."""
    return encode_uper(_pdu, "SPATEM", spatem_value(msg, station_id=station_id))


def _refuse_unmodelled(path: str, value: dict[str, Any], known: tuple[str, ...]) -> None:
    extra = sorted(set(value) - set(known))
    if extra:
        raise EtsiDecodeError(
            f"SPATEM: {path} carries {extra}, which this decoder does not model "
            f"(known: {list(known)})"
        )


def _movement_from(path: str, v: dict[str, Any]) -> MovementState:
    _refuse_unmodelled(path, v, ("movementName", "signalGroup", "state-time-speed"))
    events = []
    for k, e in enumerate(v["state-time-speed"]):
        _refuse_unmodelled(f"{path}.state-time-speed[{k}]", e, ("eventState", "timing"))
        timing = None
        if "timing" in e:
            timing = TimeChangeDetails(
                **{ours: e["timing"][theirs] for ours, theirs in _TIMING_FIELDS
                   if theirs in e["timing"]}
            )
        events.append(
            MovementEvent(event_state=MovementPhaseState(e["eventState"]), timing=timing)
        )
    return MovementState(
        signal_group=v["signalGroup"],
        movement_name=v.get("movementName"),
        state_time_speed=tuple(events),
    )


def _intersection_from(path: str, v: dict[str, Any]) -> IntersectionState:
    _refuse_unmodelled(
        path, v, ("name", "id", "revision", "status", "moy", "timeStamp", "states")
    )
    return IntersectionState(
        name=v.get("name"),
        id=IntersectionReferenceId(region=v["id"].get("region"), id=v["id"]["id"]),
        revision=v["revision"],
        status=flags_from_status(v["status"]),
        moy=v.get("moy"),
        time_stamp=v.get("timeStamp"),
        states=tuple(
            _movement_from(f"{path}.states[{k}]", ms) for k, ms in enumerate(v["states"])
        ),
    )


def spat_from_value(value: dict[str, Any]) -> tuple[int, SpatMessage]:
    """``(stationID, SpatMessage)`` of a decoded SPATEM value (raises :class:`EtsiDecodeError`)."""
    spat = value["spat"]
    try:
        _refuse_unmodelled("spat", spat, ("timeStamp", "name", "intersections"))
        msg = SpatMessage(
            moy=spat.get("timeStamp"),
            name=spat.get("name"),
            intersections=tuple(
                _intersection_from(f"spat.intersections[{k}]", ist)
                for k, ist in enumerate(spat["intersections"])
            ),
        )
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise EtsiDecodeError(
            f"SPATEM: value outside our SPaT schema at {where}: {first['msg']} "
            f"(input {first.get('input')!r})"
        ) from None
    return int(value["header"]["stationID"]), msg


def decode_spatem(data: bytes) -> tuple[int, SpatMessage]:
    """``(stationID, SpatMessage)`` of SPATEM UPER bytes; bad input raises
    :class:`EtsiDecodeError` naming what failed."""
    return spat_from_value(decode_uper(_pdu, "SPATEM", data, MESSAGE_ID_SPATEM))
