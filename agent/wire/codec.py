"""One codec: the registry from key kind to model, complete at import (phase, state, cmd,
aggregate, SPaT, proxy, misbehaviour and the slot family), :func:`key_for`, and the
:func:`encode` / :func:`decode` pair.

The models are frozen msgspec Structs (:class:`wire.MessageHeader`); encode and decode are
msgspec JSON (:mod:`agent.wire.struct_codec`), a failure mapped to its :class:`DropReason` by
:mod:`agent.wire.struct_errors`."""

from __future__ import annotations

import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

import msgspec

from agent.wire.aggregate_msg import AggregateMsg
from agent.wire.errors import DropReason, WireError
from agent.wire.header import Message, MessageHeader
from agent.wire.keys import _KEY_FIELDS, KeyKind, ParsedKey, _key, parse_key
from agent.wire.lockstep_msgs import CmdMsg, StateMsg
from agent.wire.misbehaviour_msg import MisbehaviourReport
from agent.wire.phase_msg import PhaseMsg
from agent.wire.proxy_msg import ProxyMsg
from agent.wire.slot_msgs import (
    SlotConfirmMsg,
    SlotDenyMsg,
    SlotGrantMsg,
    SlotReleaseMsg,
    SlotRequestMsg,
    SlotRevokeMsg,
    WaveAckMsg,
    WaveAdmitMsg,
    WaveTickMsg,
)
from agent.wire.spat_msg import SpatWireMsg
from agent.wire.struct_codec import decoder, encoder
from agent.wire.struct_errors import error_of
from agent.wire.struct_state import STATE
from agent.wire.units import MAX_PAYLOAD_BYTES


@dataclass(frozen=True, slots=True)
class KeyBinding:
    """How a key kind maps to a model.

    ``fields`` maps a key chunk name (``vehicle``, ``intersection``) to the payload field that
    must hold the same id; ``sender`` names the key chunk that ``sender_id`` must equal (None:
    any sender); ``subject`` names the key chunk that identifies the stream (see module doc).
    """

    model: type[Message]
    fields: Mapping[str, str] = field(default_factory=dict)
    sender: str | None = None
    subject: str | None = None


class Registry:
    """Key kind -> :class:`KeyBinding`. The default instance is :data:`REGISTRY`."""

    def __init__(self, bindings: Mapping[KeyKind, KeyBinding] | None = None) -> None:
        self._lock = threading.Lock()
        self._bindings: dict[KeyKind, KeyBinding] = dict(bindings or {})

    def register(
        self,
        kind: KeyKind | str,
        model: type[Message],
        *,
        fields: Mapping[str, str] | None = None,
        sender: str | None = None,
        subject: str | None = None,
        replace: bool = False,
    ) -> KeyBinding:
        """Bind ``kind`` to ``model`` (a frozen subclass of :data:`MessageHeader`).

        Example (how :data:`REGISTRY` binds SPaT at import): ``register("spat", SpatWireMsg,
        fields={"intersection": "intersection_id"}, subject="intersection")``.
        """
        kind = KeyKind(kind)
        if not (isinstance(model, type) and issubclass(model, MessageHeader)):
            raise TypeError(f"model {model!r} must subclass wire.MessageHeader")
        if kind is KeyKind.ALIVE:
            raise ValueError("alive keys are liveliness tokens and carry no payload model")
        names = set(_KEY_FIELDS[kind])
        binding = KeyBinding(model, dict(fields or {}), sender, subject)
        for chunk, attr in binding.fields.items():
            if chunk not in names:
                raise ValueError(f"{kind.value} keys have no chunk {chunk!r} (have {names})")
            if attr not in model.__struct_fields__:
                raise ValueError(f"{model.__name__} has no field {attr!r}")
        for named in (sender, subject):
            if named is not None and named not in names:
                raise ValueError(f"{kind.value} keys have no chunk {named!r} (have {names})")
        with self._lock:
            existing = self._bindings.get(kind)
            if existing is not None and existing != binding and not replace:
                raise ValueError(
                    f"{kind.value} already bound to {existing.model.__name__}; pass replace=True"
                )
            self._bindings[kind] = binding
        return binding

    def get(self, kind: KeyKind) -> KeyBinding | None:
        """The binding of ``kind``, or None (a dict read, atomic: the receive path calls this
        once per message; :meth:`register` writes under the lock)."""
        return self._bindings.get(kind)

    def binding_of(self, model: type[Message]) -> tuple[KeyKind, KeyBinding] | None:
        """The kind and binding registered for exactly ``model`` (None if none)."""
        with self._lock:
            for kind, binding in self._bindings.items():
                if binding.model is model:
                    return kind, binding
        return None

    def kinds(self) -> frozenset[KeyKind]:
        """Registered kinds."""
        with self._lock:
            return frozenset(self._bindings)


REGISTRY: Final = Registry()
REGISTRY.register(
    KeyKind.PHASE,
    PhaseMsg,
    fields={"vehicle": "vehicle_id", "intersection": "intersection_id"},
    sender="vehicle",
    subject="vehicle",
)
REGISTRY.register(KeyKind.STATE, StateMsg, fields={"vehicle": "vehicle_id"}, subject="vehicle")
REGISTRY.register(
    KeyKind.CMD, CmdMsg, fields={"vehicle": "vehicle_id"}, sender="vehicle", subject="vehicle"
)
REGISTRY.register(
    KeyKind.AGGREGATE,
    AggregateMsg,
    fields={"intersection": "intersection_id"},
    subject="intersection",
)
REGISTRY.register(
    KeyKind.SPAT, SpatWireMsg, fields={"intersection": "intersection_id"}, subject="intersection"
)
REGISTRY.register(KeyKind.PROXY, ProxyMsg, fields={"vehicle": "vehicle_id"}, subject="vehicle")
REGISTRY.register(
    KeyKind.MISBEHAVIOUR, MisbehaviourReport, fields={"vehicle": "vehicle_id"}, subject="vehicle"
)

_SLOT_IDS: Final = {"manager": "manager_id", "vehicle": "vehicle_id"}
_model: type[Message]
for _kind, _model, _sender, _subject in (
    # agent -> manager: the vehicle sends, one stream per manager
    (KeyKind.SLOT_REQUEST, SlotRequestMsg, "vehicle", "manager"),
    (KeyKind.SLOT_CONFIRM, SlotConfirmMsg, "vehicle", "manager"),
    (KeyKind.SLOT_RELEASE, SlotReleaseMsg, "vehicle", "manager"),
    # manager -> agent: the manager sends, one stream per vehicle
    (KeyKind.SLOT_GRANT, SlotGrantMsg, "manager", "vehicle"),
    (KeyKind.SLOT_DENY, SlotDenyMsg, "manager", "vehicle"),
    (KeyKind.SLOT_REVOKE, SlotRevokeMsg, "manager", "vehicle"),
):
    REGISTRY.register(_kind, _model, fields=_SLOT_IDS, sender=_sender, subject=_subject)
# the plant's lockstep link to the wave-slot manager: one stream per (manager, plant)
_WAVE_IDS: Final = {"manager": "manager_id", "plant": "plant_id"}
for _kind, _model, _sender in (
    (KeyKind.WAVE_TICK, WaveTickMsg, "plant"),
    (KeyKind.WAVE_ADMIT, WaveAdmitMsg, "plant"),
    (KeyKind.WAVE_ACK, WaveAckMsg, "manager"),
):
    REGISTRY.register(_kind, _model, fields=_WAVE_IDS, sender=_sender, subject="manager")

def register(kind: KeyKind | str, model: type[Message], **kwargs: Any) -> KeyBinding:
    """Register ``model`` for ``kind`` in the default :data:`REGISTRY` (see
    :meth:`Registry.register`)."""
    return REGISTRY.register(kind, model, **kwargs)


def key_for(network: str, msg: Message) -> str:
    """The key expression a registered message is published on: its kind's key chunks
    (``kv2x/<network>/<kind>/<ids...>``) filled from the payload fields the registry binds to
    them (:class:`KeyBinding` ``fields``).

    A sender asks for the same few keys every step: each key built (its ids checked) is
    remembered (at most :data:`_KEYS_MAX`), as the receive path remembers parsed keys."""
    plan = _KEY_PLANS.get(type(msg))
    if plan is None or REGISTRY.get(plan[0]) is not plan[1]:  # new, or the kind re-registered
        plan = _key_plan(type(msg))
    kind, _binding, chunks, attrs = plan
    values = tuple(str(getattr(msg, attr)) for attr in attrs)
    if network.__class__ is not str:  # validate_id refuses it
        return _key(network, kind, *zip(chunks, values, strict=True))
    cached = _KEYS.get((network, kind, values))
    if cached is None:
        cached = _key(network, kind, *zip(chunks, values, strict=True))
        if len(_KEYS) >= _KEYS_MAX:
            _KEYS.clear()
        _KEYS[(network, kind, values)] = cached
    return cached


_KEYS_MAX: Final = 4096
_KEYS: dict[tuple[str, KeyKind, tuple[str, ...]], str] = {}
"""Keys built by :func:`key_for` by network, kind and ids (cleared when full)."""
_KEY_PLANS: dict[type, tuple[KeyKind, KeyBinding, tuple[str, ...], tuple[str, ...]]] = {}
"""Per model: its kind and binding, the key chunks' labels and the fields that fill them."""


def _key_plan(model: type) -> tuple[KeyKind, KeyBinding, tuple[str, ...], tuple[str, ...]]:
    found = REGISTRY.binding_of(model)
    if found is None:
        raise TypeError(
            f"no built-in key for {model.__name__}; build it with the *_key helpers"
        )
    kind, binding = found
    attrs = []
    for chunk in _KEY_FIELDS[kind]:
        attr = binding.fields.get(chunk)
        if attr is None:
            raise TypeError(f"{model.__name__}: key chunk {chunk!r} of {kind.value!r} is "
                            "bound to no payload field; build the key with the *_key helpers")
        attrs.append(attr)
    plan = (kind, binding, tuple(f"{c} id" for c in _KEY_FIELDS[kind]), tuple(attrs))
    _KEY_PLANS[model] = plan
    return plan


def encode(msg: Message) -> bytes:
    """Compact JSON bytes of ``msg`` (UTF-8, no whitespace); for the message constructed last
    on this thread, the bytes its construction check encoded (one encoding per message)."""
    last = STATE.encoded
    if last is not None and last[0] is msg:
        return last[1]
    return encoder().encode(msg)


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def decode(
    key_expr: str,
    payload: bytes | bytearray | memoryview,
    *,
    registry: Registry = REGISTRY,
    max_bytes: int = MAX_PAYLOAD_BYTES,
) -> Message:
    """Parse ``payload`` received on ``key_expr`` into its registered model.

    Raises :class:`WireError` with the :class:`DropReason`: OVERSIZED (checked before parsing),
    UNKNOWN_KEY, MALFORMED, UNKNOWN_VERSION, OUT_OF_RANGE, SPOOFED.
    """
    return _decode(key_expr, payload, registry, max_bytes)[0]


def decode_as(
    model: type[Message],
    payload: bytes | bytearray | memoryview,
    *,
    max_bytes: int = MAX_PAYLOAD_BYTES,
) -> Message:
    """Parse ``payload`` as ``model`` without a key (no key or id binding checks): what
    :func:`decode` does after the key; :class:`WireError` OVERSIZED, MALFORMED,
    UNKNOWN_VERSION or OUT_OF_RANGE."""
    size = len(payload)
    if size > max_bytes:
        raise WireError(DropReason.OVERSIZED, f"payload is {size} bytes, limit {max_bytes}")
    return _decode_model(model, payload)


def _decode_model(model: type[Message], payload: bytes | bytearray | memoryview) -> Message:
    STATE.decoding = True
    try:
        msg: Message = decoder(model).decode(payload)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise error_of(model, exc, bytes(payload)) from None
    finally:
        STATE.decoding = False
    return msg


def _decode(
    key_expr: str,
    payload: bytes | bytearray | memoryview,
    registry: Registry,
    max_bytes: int,
) -> tuple[Message, ParsedKey, KeyBinding]:
    size = len(payload)
    if size > max_bytes:
        raise WireError(
            DropReason.OVERSIZED, f"payload on {key_expr!r} is {size} bytes, limit {max_bytes}"
        )
    parsed = parse_key(key_expr)
    binding = registry.get(parsed.kind)
    if binding is None:
        raise WireError(
            DropReason.UNKNOWN_KEY, f"no model registered for kind {parsed.kind.value!r}"
        )
    msg = _decode_model(binding.model, payload)
    for chunk, attr in binding.fields.items():
        value = getattr(msg, attr)
        if value != parsed.ids[chunk]:
            raise WireError(
                DropReason.SPOOFED,
                f"field {attr}={_short(value)} differs from {chunk} {parsed.ids[chunk]!r} "
                f"in key {key_expr!r}",
            )
    if binding.sender is not None and msg.sender_id != parsed.ids[binding.sender]:
        raise WireError(
            DropReason.SPOOFED,
            f"field sender_id={msg.sender_id!r} differs from {binding.sender} "
            f"{parsed.ids[binding.sender]!r} in key {key_expr!r}",
        )
    return msg, parsed, binding
