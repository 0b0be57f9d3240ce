"""Key expressions: ``kv2x/<network>/<kind>/<ids...>`` builders, subscriptions and
:func:`parse_key` (see the table in :mod:`wire`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType
from typing import Final

from agent.wire.errors import DropReason, WireError
from agent.wire.units import PREFIX, InvalidIdError, validate_id


class KeyKind(StrEnum):
    """The third chunk of a key expression."""

    PHASE = "phase"
    STATE = "state"
    CMD = "cmd"
    SPAT = "spat"
    AGGREGATE = "aggregate"
    DESIGN = "design"
    ALIVE = "alive"
    MISBEHAVIOUR = "misbehaviour"
    PROXY = "proxy"
    SLOT_REQUEST = "slot_request"
    SLOT_CONFIRM = "slot_confirm"
    SLOT_RELEASE = "slot_release"
    SLOT_GRANT = "slot_grant"
    SLOT_DENY = "slot_deny"
    SLOT_REVOKE = "slot_revoke"
    WAVE_TICK = "wave_tick"
    WAVE_ADMIT = "wave_admit"
    WAVE_ACK = "wave_ack"


_KEY_FIELDS: Final[Mapping[KeyKind, tuple[str, ...]]] = {
    KeyKind.PHASE: ("intersection", "vehicle"),
    KeyKind.STATE: ("vehicle",),
    KeyKind.CMD: ("vehicle",),
    KeyKind.SPAT: ("intersection",),
    KeyKind.AGGREGATE: ("intersection",),
    KeyKind.DESIGN: (),
    KeyKind.ALIVE: ("role", "id"),
    KeyKind.MISBEHAVIOUR: ("vehicle",),
    KeyKind.PROXY: ("vehicle",),
    KeyKind.SLOT_REQUEST: ("manager", "vehicle"),
    KeyKind.SLOT_CONFIRM: ("manager", "vehicle"),
    KeyKind.SLOT_RELEASE: ("manager", "vehicle"),
    KeyKind.SLOT_GRANT: ("manager", "vehicle"),
    KeyKind.SLOT_DENY: ("manager", "vehicle"),
    KeyKind.SLOT_REVOKE: ("manager", "vehicle"),
    KeyKind.WAVE_TICK: ("manager", "plant"),
    KeyKind.WAVE_ADMIT: ("manager", "plant"),
    KeyKind.WAVE_ACK: ("manager", "plant"),
}
"""Id chunks after ``kv2x/<network>/<kind>`` for every kind."""

ALIVE_ROLES: Final = frozenset(
    {"agent", "plant", "router", "spat", "roadside", "design", "slots"}
)
"""Conventional liveliness roles (any valid id is accepted)."""


def _key(network: str, kind: KeyKind, *ids: tuple[str, str]) -> str:
    chunks = [PREFIX, validate_id(network, "network id"), kind.value]
    chunks.extend(validate_id(value, what) for what, value in ids)
    return "/".join(chunks)


def phase_key(network: str, intersection_id: str, vehicle_id: str) -> str:
    """``kv2x/<network>/phase/<intersection>/<vehicle>``."""
    return _key(
        network,
        KeyKind.PHASE,
        ("intersection id", intersection_id),
        ("vehicle id", vehicle_id),
    )


def _two_level_subscription(network: str, chunk: str, second: str | None) -> str:
    """``kv2x/<network>/<chunk>/<second>/*``, or ``kv2x/<network>/<chunk>/**`` for ``None``."""
    base = f"{PREFIX}/{validate_id(network, 'network id')}/{chunk}"
    return base + "/**" if second is None else f"{base}/{second}/*"


def phase_subscription(network: str, intersection_id: str | None = None) -> str:
    """Phase subscription: one intersection's approaching vehicles, or all (``None``)."""
    if intersection_id is not None:
        intersection_id = validate_id(intersection_id, "intersection id")
    return _two_level_subscription(network, KeyKind.PHASE.value, intersection_id)


def state_key(network: str, vehicle_id: str) -> str:
    """``kv2x/<network>/state/<vehicle>``."""
    return _key(network, KeyKind.STATE, ("vehicle id", vehicle_id))


def cmd_key(network: str, vehicle_id: str) -> str:
    """``kv2x/<network>/cmd/<vehicle>``."""
    return _key(network, KeyKind.CMD, ("vehicle id", vehicle_id))


def proxy_key(network: str, vehicle_id: str) -> str:
    """``kv2x/<network>/proxy/<vehicle>`` (the roadside's proxy of an orphaned vehicle)."""
    return _key(network, KeyKind.PROXY, ("vehicle id", vehicle_id))


def kind_subscription(network: str, kind: KeyKind) -> str:
    """``kv2x/<network>/<kind>/*``: every key of a one-id kind."""
    return f"{PREFIX}/{validate_id(network, 'network id')}/{kind.value}/*"


def proxy_subscription(network: str) -> str:
    """``kv2x/<network>/proxy/*``: every proxy."""
    return kind_subscription(network, KeyKind.PROXY)


def spat_key(network: str, intersection_id: str) -> str:
    """``kv2x/<network>/spat/<intersection>``."""
    return _key(network, KeyKind.SPAT, ("intersection id", intersection_id))


ETSI_CHUNK: Final = "etsi"
"""Third chunk of the ETSI keys: ``kv2x/<network>/etsi/<message>/<intersection>``. Their payloads
are ASN.1 UPER (SPATEM, MAPEM; :mod:`infrastructure.spat.etsi_spatem`), not JSON wire models, so
they are not a :class:`KeyKind` (:func:`parse_key` refuses them) and no subscription on
``spat/**`` or any other kind sees them."""


class EtsiMessage(StrEnum):
    """The fourth chunk of an ETSI key."""

    SPATEM = "spatem"
    MAPEM = "mapem"


def etsi_key(network: str, message: EtsiMessage, intersection_id: str) -> str:
    """``kv2x/<network>/etsi/<spatem|mapem>/<intersection>``."""
    return "/".join((PREFIX, validate_id(network, "network id"), ETSI_CHUNK,
                     EtsiMessage(message).value, validate_id(intersection_id, "intersection id")))


def spatem_key(network: str, intersection_id: str) -> str:
    """``kv2x/<network>/etsi/spatem/<intersection>``: the SPATEM beside the JSON SPaT."""
    return etsi_key(network, EtsiMessage.SPATEM, intersection_id)


def mapem_key(network: str, intersection_id: str) -> str:
    """``kv2x/<network>/etsi/mapem/<intersection>``: the intersection's MAPEM."""
    return etsi_key(network, EtsiMessage.MAPEM, intersection_id)


def etsi_subscription(network: str, message: EtsiMessage | None = None) -> str:
    """Every intersection's SPATEM or MAPEM (``kv2x/<network>/etsi/<message>/*``), or both
    (``None``: ``kv2x/<network>/etsi/**``)."""
    chunk = None if message is None else EtsiMessage(message).value
    return _two_level_subscription(network, ETSI_CHUNK, chunk)


def aggregate_key(network: str, intersection_id: str) -> str:
    """``kv2x/<network>/aggregate/<intersection>``."""
    return _key(network, KeyKind.AGGREGATE, ("intersection id", intersection_id))


def aggregate_subscription(network: str) -> str:
    """``kv2x/<network>/aggregate/*``: every intersection's roadside aggregate."""
    return kind_subscription(network, KeyKind.AGGREGATE)


def misbehaviour_key(network: str, vehicle_id: str) -> str:
    """``kv2x/<network>/misbehaviour/<vehicle>``."""
    return _key(network, KeyKind.MISBEHAVIOUR, ("vehicle id", vehicle_id))


def misbehaviour_subscription(network: str) -> str:
    """``kv2x/<network>/misbehaviour/*``: the roadside's reports on every vehicle."""
    return kind_subscription(network, KeyKind.MISBEHAVIOUR)


SLOT_KINDS: Final = frozenset(
    {KeyKind.SLOT_REQUEST, KeyKind.SLOT_CONFIRM, KeyKind.SLOT_RELEASE, KeyKind.SLOT_GRANT,
     KeyKind.SLOT_DENY, KeyKind.SLOT_REVOKE}
)
"""The kinds of the slot family (:mod:`agent.wire.slot_msgs`); their keys are
``kv2x/<network>/<kind>/<manager>/<vehicle>``."""
SLOT_TO_MANAGER: Final = (KeyKind.SLOT_REQUEST, KeyKind.SLOT_CONFIRM, KeyKind.SLOT_RELEASE)
"""The slot kinds an agent sends to a manager."""
SLOT_TO_AGENT: Final = (KeyKind.SLOT_GRANT, KeyKind.SLOT_DENY, KeyKind.SLOT_REVOKE)
"""The slot kinds a manager sends to an agent."""


def _slot_kind(kind: KeyKind | str) -> KeyKind:
    kind = KeyKind(kind)
    if kind not in SLOT_KINDS:
        raise ValueError(f"kind {kind.value!r} is not a slot kind "
                         f"({', '.join(sorted(k.value for k in SLOT_KINDS))})")
    return kind


def slot_key(network: str, kind: KeyKind | str, manager_id: str, vehicle_id: str) -> str:
    """``kv2x/<network>/<slot kind>/<manager>/<vehicle>``."""
    return _key(network, _slot_kind(kind), ("manager id", manager_id), ("vehicle id", vehicle_id))


def slot_manager_subscription(network: str, kind: KeyKind | str, manager_id: str) -> str:
    """``kv2x/<network>/<slot kind>/<manager>/*``: what every vehicle sends one manager."""
    base = f"{PREFIX}/{validate_id(network, 'network id')}/{_slot_kind(kind).value}"
    return f"{base}/{validate_id(manager_id, 'manager id')}/*"


def slot_vehicle_subscription(network: str, kind: KeyKind | str, vehicle_id: str) -> str:
    """``kv2x/<network>/<slot kind>/*/<vehicle>``: what every manager sends one vehicle."""
    base = f"{PREFIX}/{validate_id(network, 'network id')}/{_slot_kind(kind).value}"
    return f"{base}/*/{validate_id(vehicle_id, 'vehicle id')}"


WAVE_LINK_KINDS: Final = (KeyKind.WAVE_TICK, KeyKind.WAVE_ADMIT, KeyKind.WAVE_ACK)
"""The plant's lockstep link to the wave-slot manager (:mod:`agent.wire.slot_msgs`)."""


def wave_link_key(network: str, kind: KeyKind | str, manager_id: str, plant_id: str) -> str:
    """``kv2x/<network>/<wave_tick|wave_admit|wave_ack>/<manager>/<plant>``."""
    kind = KeyKind(kind)
    if kind not in WAVE_LINK_KINDS:
        raise ValueError(f"kind {kind.value!r} is not a wave link kind")
    return _key(network, kind, ("manager id", manager_id), ("plant id", plant_id))


def design_key(network: str) -> str:
    """``kv2x/<network>/design`` (queryable)."""
    return _key(network, KeyKind.DESIGN)


def alive_key(network: str, role: str, node_id: str) -> str:
    """``kv2x/<network>/alive/<role>/<id>`` (liveliness token)."""
    return _key(network, KeyKind.ALIVE, ("role", role), ("id", node_id))


def alive_subscription(network: str, role: str | None = None) -> str:
    """Liveliness subscription for one role, or every role (``None``)."""
    base = f"{PREFIX}/{validate_id(network, 'network id')}/{KeyKind.ALIVE.value}"
    if role is None:
        return base + "/**"
    return f"{base}/{validate_id(role, 'role')}/*"


@dataclass(frozen=True, slots=True)
class ParsedKey:
    """A concrete key expression split into its parts."""

    network: str
    kind: KeyKind
    ids: Mapping[str, str]
    """Id chunks by name (``intersection``, ``vehicle``, ``role``, ``id``)."""


_PARSED: dict[str, ParsedKey] = {}
"""Keys parsed before (a receiver sees the same few keys every step); cleared when full."""
_PARSED_MAX: Final = 4096


def parse_key(key_expr: str) -> ParsedKey:
    """Split a concrete key expression; raise :class:`WireError` (UNKNOWN_KEY) if not ours.

    A key that parsed is remembered (at most :data:`_PARSED_MAX`; its ``ids`` read-only), so
    the receive path checks each key's chunks once, not once per message."""
    if key_expr.__class__ is str:
        known = _PARSED.get(key_expr)
        if known is not None:
            return known
    parsed = _parse_key(key_expr)
    if len(_PARSED) >= _PARSED_MAX:
        _PARSED.clear()
    _PARSED[key_expr] = parsed
    return parsed


def _parse_key(key_expr: str) -> ParsedKey:
    if not isinstance(key_expr, str):
        raise WireError(DropReason.UNKNOWN_KEY, f"key expression {key_expr!r} is not a str")
    chunks = key_expr.split("/")
    if len(chunks) < 3 or chunks[0] != PREFIX:
        raise WireError(
            DropReason.UNKNOWN_KEY, f"key expression {key_expr!r} is not kv2x/<network>/<kind>/..."
        )
    try:
        kind = KeyKind(chunks[2])
    except ValueError:
        raise WireError(
            DropReason.UNKNOWN_KEY,
            f"key expression {key_expr!r}: unknown kind {chunks[2]!r} "
            f"(known: {', '.join(k.value for k in KeyKind)})",
        ) from None
    names = _KEY_FIELDS[kind]
    values = chunks[3:]
    if len(values) != len(names):
        layout = "/".join([PREFIX, "<network>", kind.value, *(f"<{n}>" for n in names)])
        raise WireError(
            DropReason.UNKNOWN_KEY, f"key expression {key_expr!r} does not match {layout}"
        )
    try:
        validate_id(chunks[1], "network id")
        for name, value in zip(names, values, strict=True):
            validate_id(value, f"{name} id")
    except InvalidIdError as exc:
        raise WireError(DropReason.UNKNOWN_KEY, f"key expression {key_expr!r}: {exc}") from None
    return ParsedKey(chunks[1], kind, MappingProxyType(dict(zip(names, values, strict=True))))
