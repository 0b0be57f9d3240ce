"""The wire format of kuramoto-v2x: key expressions, message models, encode/decode, receive filter.

Pure package (msgspec, pydantic and numpy only; no zenoh import), so the agent core, the
in-process simulator and the tests can use it where zenoh is absent. Modules:
:mod:`agent.wire.units`
(bounds, ids, angles), one per message family (:mod:`agent.wire.phase_msg`,
:mod:`agent.wire.lockstep_msgs`,
:mod:`agent.wire.aggregate_msg`, :mod:`agent.wire.spat_msg`, :mod:`agent.wire.proxy_msg`) over
:mod:`agent.wire.header`, :mod:`agent.wire.keys`, :mod:`agent.wire.errors`, :mod:`agent.wire.codec`
(registry, encode,
decode), :mod:`agent.wire.receive` (receive filter) and :mod:`agent.wire.latency` (latency
compensation).
``import wire`` then ``wire.X``.

Key expressions
---------------
All keys live under ``kv2x/<network>/``. ``<network>``, ``<intersection>``, ``<vehicle>``,
``<role>`` and ``<id>`` are *ids*: 1..64 characters, none of ``/ * $ # ?`` nor whitespace
(see :func:`validate_id`).

=================================================  =========  ================  =============  =====
Key expression                                     Kind       Payload model     Direction      Bound
=================================================  =========  ================  =============  =====
``kv2x/<network>/phase/<intersection>/<vehicle>``  phase      ``PhaseMsg``      agent->all     S V I
``kv2x/<network>/state/<vehicle>``                 state      ``StateMsg``      plant->agent   V
``kv2x/<network>/cmd/<vehicle>``                   cmd        ``CmdMsg``        agent->plant   S V
``kv2x/<network>/spat/<intersection>``             spat       ``SpatWireMsg``   SPaT->all      I
``kv2x/<network>/aggregate/<intersection>``        aggregate  ``AggregateMsg``  roadside->all  I
``kv2x/<network>/proxy/<vehicle>``                 proxy      ``ProxyMsg``      roadside->all  V
``kv2x/<network>/design``                          design     ``DesignMsg``     plant (query)  --
``kv2x/<network>/misbehaviour/<vehicle>``          misbeh.    ``Misbehaviour``  roadside->all  V
                                                              ``Report``
``kv2x/<network>/alive/<role>/<id>``               alive      none (token)      liveliness     --
``kv2x/<network>/slot_<k>/<manager>/<vehicle>``   slot_<k>   ``Slot<K>Msg``    both ways      SRVM
``kv2x/<network>/wave_<k>/<manager>/<plant>``      wave_<k>   ``Wave<K>Msg``    both ways      PRM
=================================================  =========  ================  =============  =====

Bound: S = ``sender_id`` must equal the vehicle id of the key; V = ``vehicle_id`` must equal it;
I = ``intersection_id`` must equal the intersection of the key; M = ``manager_id`` must equal
the manager of the key, R = ``sender_id`` must equal it. The slot family
(:mod:`agent.wire.slot_msgs`): ``<k>`` = request, confirm, release (agent->manager, S) and
grant, deny, revoke (manager->agent, R); the plant's lockstep link to the wave-slot manager:
``<k>`` = tick, admit (plant->manager; P: ``plant_id`` and ``sender_id`` must equal the plant of
the key) and ack (manager->plant, R). A mismatch is
:attr:`DropReason.SPOOFED`. The registry (:data:`REGISTRY`) is complete at import: every model
above is bound when ``wire`` is imported, the design key's :class:`DesignMsg` (the plant's
scenario and its hash) and the misbehaviour key's :class:`MisbehaviourReport` included.

The intersection level of phase keys lets a topology become a subscription:
``kv2x/<net>/phase/I11/*`` (corridor/local: peers approaching I11), ``kv2x/<net>/phase/**``
(all-to-all); see :func:`phase_subscription`.

Streams and sequence numbers
----------------------------
A *stream* is ``(kind, sender_id, subject, epoch)`` where the subject is the vehicle (phase,
state, cmd) or intersection (aggregate, spat) of the key and the epoch is the sender's session id
(:func:`new_epoch`, drawn once per process start). A sender numbers each stream's messages
``seq`` = 0, 1, 2, ... and stamps them with its clock ``stamp_ns`` [ns since the Unix epoch]. A
vehicle's phase stream keeps counting when its phase key moves to the next intersection. The
receive filter accepts a ``seq`` at most ``seq_window`` ahead of the stream's last accepted one
(FAR_AHEAD otherwise, never adopted), and re-syncs a stream on a new epoch or after it expired.

Angles: every ``*_rad`` phase field is wrapped to ``[0, 2pi)`` on construction and decode.
Units are in the field names (``_m``, ``_mps``, ``_mps2``, ``_mps3``, ``_s``, ``_ns``, ``_rad``).

May import: nothing else of ours (msgspec, pydantic, numpy).
"""

from agent.wire import slot_msgs
from agent.wire.aggregate_msg import AggregateMsg
from agent.wire.codec import REGISTRY, KeyBinding, Registry, decode, encode, key_for, register
from agent.wire.design import MAX_DESIGN_BYTES, DesignMsg
from agent.wire.errors import DropReason, InvalidMessageError, WireError
from agent.wire.header import Message, MessageHeader, new_epoch
from agent.wire.keys import (
    ALIVE_ROLES,
    ETSI_CHUNK,
    SLOT_KINDS,
    SLOT_TO_AGENT,
    SLOT_TO_MANAGER,
    EtsiMessage,
    KeyKind,
    ParsedKey,
    aggregate_key,
    aggregate_subscription,
    alive_key,
    alive_subscription,
    cmd_key,
    design_key,
    etsi_key,
    etsi_subscription,
    kind_subscription,
    mapem_key,
    misbehaviour_key,
    misbehaviour_subscription,
    parse_key,
    phase_key,
    phase_subscription,
    proxy_key,
    proxy_subscription,
    slot_key,
    slot_manager_subscription,
    slot_vehicle_subscription,
    spat_key,
    spatem_key,
    state_key,
    wave_link_key,
)
from agent.wire.latency import advance_phase, advance_phases
from agent.wire.lockstep_msgs import CmdMsg, StateMsg, TrackerPath
from agent.wire.misbehaviour_msg import MisbehaviourReport
from agent.wire.phase_msg import PhaseMsg
from agent.wire.proxy_msg import ProxyMsg, ProxyReason
from agent.wire.receive import DEFAULT_SEQ_WINDOW, ReceiveFilter
from agent.wire.report_screen import REPORT_TTL_NS, ReportScreen
from agent.wire.slot_msgs import *  # noqa: F403 (its __all__ is part of ours)
from agent.wire.spat_msg import SpatWireMsg
from agent.wire.struct_units import Id, PhaseRad
from agent.wire.units import (
    MAX_ABS_ACCEL_MPS2,
    MAX_ABS_JERK_MPS3,
    MAX_ABS_OMEGA_RAD_S,
    MAX_ABS_S_M,
    MAX_ACTIVE_IDS,
    MAX_GAP_M,
    MAX_ID_LEN,
    MAX_INT64,
    MAX_PAYLOAD_BYTES,
    MAX_PLAN_LEN,
    MAX_SPEED_MPS,
    PREFIX,
    SCHEMA_VERSION,
    TWO_PI,
    InvalidIdError,
    validate_id,
    wrap_phase,
)

__all__ = [
    "ETSI_CHUNK",
    "EtsiMessage",
    "etsi_key",
    "etsi_subscription",
    "mapem_key",
    "spatem_key",
    "ALIVE_ROLES",
    "DEFAULT_SEQ_WINDOW",
    "MAX_ABS_ACCEL_MPS2",
    "MAX_ABS_JERK_MPS3",
    "MAX_ABS_OMEGA_RAD_S",
    "MAX_ABS_S_M",
    "MAX_ACTIVE_IDS",
    "MAX_DESIGN_BYTES",
    "MAX_GAP_M",
    "MAX_ID_LEN",
    "MAX_INT64",
    "MAX_PAYLOAD_BYTES",
    "MAX_PLAN_LEN",
    "MAX_SPEED_MPS",
    "PREFIX",
    "REGISTRY",
    "SCHEMA_VERSION",
    "TWO_PI",
    "AggregateMsg",
    "CmdMsg",
    "DesignMsg",
    "DropReason",
    "Id",
    "InvalidIdError",
    "InvalidMessageError",
    "KeyBinding",
    "KeyKind",
    "Message",
    "MessageHeader",
    "MisbehaviourReport",
    "ParsedKey",
    "PhaseMsg",
    "PhaseRad",
    "ProxyMsg",
    "ProxyReason",
    "REPORT_TTL_NS",
    "ReceiveFilter",
    "ReportScreen",
    "Registry",
    "SLOT_KINDS",
    "SLOT_TO_AGENT",
    "SLOT_TO_MANAGER",
    "SpatWireMsg",
    "StateMsg",
    "TrackerPath",
    "WireError",
    "advance_phase",
    "advance_phases",
    "aggregate_key",
    "aggregate_subscription",
    "alive_key",
    "alive_subscription",
    "cmd_key",
    "decode",
    "design_key",
    "encode",
    "key_for",
    "kind_subscription",
    "misbehaviour_key",
    "misbehaviour_subscription",
    "new_epoch",
    "parse_key",
    "phase_key",
    "phase_subscription",
    "proxy_key",
    "proxy_subscription",
    "register",
    "slot_key",
    "slot_manager_subscription",
    "wave_link_key",
    "slot_vehicle_subscription",
    "spat_key",
    "state_key",
    "validate_id",
    "wrap_phase",
]
__all__ += slot_msgs.__all__
