"""The slot family: an agent's requests for wave slots and a roadside slot manager's answers.

The slot manager (:mod:`infrastructure.slots.manager_core`) owns the slots of a set of nodes
(boxes, or the virtual stop lines at the ends of exit segments) and runs the earliest-feasible-
sequence scheduler (:mod:`infrastructure.slots.wave_slots`) on them. Every key is
``kv2x/<network>/<kind>/<manager>/<vehicle>`` (:func:`wire.slot_key`):

================  =======================  ==============  ====================================
Kind              Model                    Direction       Meaning
================  =======================  ==============  ====================================
``slot_request``  :class:`SlotRequestMsg`  agent->manager  one slot per hop, earliest sequence
``slot_confirm``  :class:`SlotConfirmMsg`  agent->manager  take a tentative grant (hold it)
``slot_release``  :class:`SlotReleaseMsg`  agent->manager  give a grant back
``slot_grant``    :class:`SlotGrantMsg`    manager->agent  the slots; ``confirmed`` once held
``slot_deny``     :class:`SlotDenyMsg`     manager->agent  a request refused, with its reason
``slot_revoke``   :class:`SlotRevokeMsg`   manager->agent  a grant ended (released, expired...)
================  =======================  ==============  ====================================

Bound (a mismatch is :attr:`DropReason.SPOOFED`): ``vehicle_id`` and ``manager_id`` equal the key's
chunks; ``sender_id`` equals the vehicle (agent->manager) or the manager (manager->agent).

Lifecycle: a grant is *tentative* until the vehicle confirms it; the manager drops a tentative
grant at ``expires_s`` (a :class:`SlotRevokeMsg` with reason ``expired``), so an agent that dies
between two managers' answers frees its slots. A confirmed grant is held until the vehicle
releases it or the manager revokes it. A repeated request (same ``request_id``) or confirm gets
the same answer again (idempotent), so an agent may resend on a timeout.

Slots are indices on the Kuramoto clock (slot ``j`` of a node is the instant the unwrapped mean
phase reads ``Phi_node + j pi``); nodes, movements and lanes are the scheduler's integer indices
of the design (the same in every process of a run: the design travels with its hash). Times
``*_s`` are the manager's clock [s]: wall time or simulation time (the manager's ``clock``).
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Annotated, Final

import msgspec

from agent.wire.header import MessageHeader
from agent.wire.struct_units import Id, Int64, PositionM, SpeedMps, StepIndex, TimeS

__all__ = [
    "MAX_ABS_CLOCK_PSI_RAD",
    "MAX_ABS_SLOT",
    "MAX_CLOCK_S",
    "MAX_DETAIL_LEN",
    "MAX_INDEX",
    "MAX_LANE_KEY",
    "MAX_SEP_SLOTS",
    "MAX_SLOT_HOPS",
    "MAX_SLOT_STEP",
    "MAX_SLOT_WINDOW",
    "SlotConfirmMsg",
    "SlotDenyMsg",
    "SlotDenyReason",
    "SlotGrantMsg",
    "SlotHopWire",
    "SlotReleaseMsg",
    "SlotRequestMsg",
    "SlotRevokeMsg",
    "SlotRevokeReason",
    "WaveAckMsg",
    "WaveAdmitMsg",
    "WaveTickMsg",
    "check_hops",
    "check_slot_window",
    "MAX_WAVE_LINK_BYTES",
    "MAX_WAVE_ROWS",
]

MAX_SLOT_HOPS: Final = 32
"""Most hops (nodes) one request may ask for (a route across a 5 x 5 grid has 6)."""
MAX_ABS_SLOT: Final = 1_000_000_000
"""Largest slot index magnitude (half waves of about 1 s: 30 years)."""
MAX_SLOT_WINDOW: Final = 4096
"""Most candidate first-hop slots of a request, ``latest_slot - earliest_slot`` (bounds the
scheduler's search with its ``max_checks``)."""
MAX_SLOT_STEP: Final = 4096
"""Largest slot increment between two hops (``max_step``; a link of 4 km at 1 m/s)."""
MAX_INDEX: Final = 1_000_000
"""Largest node, movement or lane index."""
MAX_LANE_KEY: Final = 1.0e12
"""Largest lane-order key magnitude (an entry time [s] or a slot index)."""
MAX_SEP_SLOTS: Final = 1000
"""Largest conflict separation a request may ask for [slots]."""
MAX_DETAIL_LEN: Final = 240
"""Longest free-text detail of a refusal [characters]."""
MAX_CLOCK_S: Final = 1.0e10
"""Largest manager-clock time [s]: simulation time, or Unix time (about 1.8e9 s today)."""

MAX_ABS_CLOCK_PSI_RAD: Final = 2.0 * math.pi * (MAX_ABS_SLOT + 1)
"""Largest magnitude of an unwrapped mean phase on a grant [rad] (:data:`MAX_ABS_SLOT` waves)."""

Slot = Annotated[int, msgspec.Meta(ge=-MAX_ABS_SLOT, le=MAX_ABS_SLOT)]
"""A slot index on the Kuramoto clock [half waves]."""
Step = Annotated[int, msgspec.Meta(ge=0, le=MAX_SLOT_STEP)]
"""A slot increment between two hops [half waves]."""
NodeIndex = Annotated[int, msgspec.Meta(ge=0, le=MAX_INDEX)]
MovementIndex = Annotated[int, msgspec.Meta(ge=-1, le=MAX_INDEX)]
"""A movement index; -1: none (the end of an exit segment)."""
LaneKey = Annotated[float, msgspec.Meta(ge=-MAX_LANE_KEY, le=MAX_LANE_KEY)]
SepSlots = Annotated[int, msgspec.Meta(ge=1, le=MAX_SEP_SLOTS)]
RequestId = Int64
"""A vehicle's request counter (increasing per vehicle and manager)."""
GrantId = Annotated[int, msgspec.Meta(ge=1, le=2**63 - 1)]
"""A manager's grant number (from 1, unique per manager run)."""
Detail = Annotated[str, msgspec.Meta(max_length=MAX_DETAIL_LEN)]
HopIndex = Annotated[int, msgspec.Meta(ge=0, le=MAX_SLOT_HOPS - 1)]
"""A hop of a grant (0: the first)."""
ClockPsiRad = Annotated[
    float, msgspec.Meta(ge=-MAX_ABS_CLOCK_PSI_RAD, le=MAX_ABS_CLOCK_PSI_RAD)
]
"""An unwrapped mean phase of the manager's clock [rad]."""
ClockS = Annotated[float, msgspec.Meta(ge=0.0, le=MAX_CLOCK_S)]
"""A time on the manager's clock [s]: simulation time or Unix time (module docstring)."""


class SlotHopWire(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """One hop of a request, on the wire and in the slot scheduler's records
    (:mod:`infrastructure.slots.wave_slots`): the slot at ``node`` is when the front crosses the
    stop line of ``lane`` (the segment ending there) and starts ``movement`` through the box
    (-1: none, the end of an exit segment); ``min_step_slots``..``max_step_slots`` bound the
    slot increment from the previous hop (the travel times the vehicle's speed bounds allow; 0
    on the first hop)."""

    node: NodeIndex
    movement: MovementIndex
    lane: NodeIndex
    min_step_slots: Step = 0
    max_step_slots: Step = 0


Hops = Annotated[tuple[SlotHopWire, ...], msgspec.Meta(min_length=1, max_length=MAX_SLOT_HOPS)]
Slots = Annotated[tuple[Slot, ...], msgspec.Meta(min_length=1, max_length=MAX_SLOT_HOPS)]


def check_hops(hops: tuple[SlotHopWire, ...], where: str = "") -> None:
    """The hops of a request or grant (on the wire, and in the slot scheduler): after the
    first, a slot step of at least one with ``min_step_slots <= max_step_slots``, and no node
    twice running. ``where`` prefixes the field in the error (``"request."``)."""
    for i, hop in enumerate(hops):
        if i == 0:
            continue
        if hop.min_step_slots < 1:
            raise ValueError(f"{where}hops[{i}].min_step_slots={hop.min_step_slots}: must be "
                             ">= 1 after the first hop")
        if hop.max_step_slots < hop.min_step_slots:
            raise ValueError(f"{where}hops[{i}].max_step_slots={hop.max_step_slots}: must be "
                             f">= min_step_slots={hop.min_step_slots}")
    nodes = [h.node for h in hops]
    # a route may pass a node twice (a loop of right turns round a block), never twice running
    for i in range(1, len(nodes)):
        if nodes[i] == nodes[i - 1]:
            raise ValueError(f"{where}hops nodes={nodes}: hops[{i}] repeats the node of "
                             f"hops[{i - 1}]")


def check_slot_window(earliest_slot: int, latest_slot: int, where: str = "") -> None:
    """A request's first-hop window: ``earliest_slot <= latest_slot``, at most
    :data:`MAX_SLOT_WINDOW` slots wide (on the wire, and in the slot scheduler). ``where``
    prefixes the field in the error (``"request."``)."""
    window = latest_slot - earliest_slot
    if window < 0:
        raise ValueError(f"{where}latest_slot={latest_slot}: must be >= "
                         f"earliest_slot={earliest_slot}")
    if window > MAX_SLOT_WINDOW:
        raise ValueError(f"{where}latest_slot - earliest_slot={window}: limit {MAX_SLOT_WINDOW}")


class SlotRequestMsg(MessageHeader, frozen=True, kw_only=True):
    """A vehicle asks one manager for one slot per hop (agent -> manager), key
    ``kv2x/<net>/slot_request/<manager>/<vehicle>``.

    The first hop's slot lies in ``[earliest_slot, latest_slot]``; ``lane_key`` orders the
    vehicle on the first hop's lane (larger: further back): a slot index at the lane's upstream
    node when ``lane_key_is_slot`` (the vehicle's slot there, granted by the manager upstream),
    else e.g. its entry time [s]."""

    vehicle_id: Id
    manager_id: Id
    request_id: RequestId
    hops: Hops
    earliest_slot: Slot
    latest_slot: Slot
    t_s: ClockS
    """The agent's clock when it asked [s] (the manager's clock domain)."""
    lane_key: LaneKey
    lane_key_is_slot: bool = False
    first_conflict_sep_slots: SepSlots | None = None
    """Conflict separation at the first hop when the vehicle crosses it slower than designed;
    None: the manager's."""
    regrant: bool = False
    """The vehicle missed its granted slot at ``hops[0]`` (the hop it is on; its controller's
    slot check held it): give it a later one there, and the vehicles behind it on that lane
    new ones (``kuramoto-slots``, :meth:`agent.safety.wave_slot_reservation.
    WaveSlotReservation.regrant`; ``earliest_slot`` is its missed slot plus one)."""

    def _consistent(self) -> None:
        check_slot_window(self.earliest_slot, self.latest_slot)
        check_hops(self.hops)


class SlotGrantMsg(MessageHeader, frozen=True, kw_only=True):
    """The slots a manager granted (manager -> agent), key
    ``kv2x/<net>/slot_grant/<manager>/<vehicle>``: ``slots[i]`` at ``hops[i]``.

    Tentative (``confirmed`` false) until the vehicle confirms it, and dropped at ``expires_s``
    if it does not; sent again with ``confirmed`` true when the confirmation arrived (the
    vehicle holds the slots from then on, until it releases them or the manager revokes them).
    """

    vehicle_id: Id
    manager_id: Id
    request_id: RequestId
    grant_id: GrantId
    hops: Hops
    slots: Slots
    issued_s: ClockS
    expires_s: ClockS
    """A tentative grant ends here unless confirmed [s, manager clock]."""
    confirmed: bool = False
    take_hop: HopIndex | None = None
    """``kuramoto-slots``: the hop the vehicle is on, whose granted crest it takes now; its
    phase there is ``Psi(t) - 2 pi slots[take_hop]`` with ``Psi`` the manager's clock below
    (None: a plain grant)."""
    clock_t_s: ClockS | None = None
    """The time of ``clock_psi_rad`` [s, manager clock] (with ``take_hop``)."""
    clock_psi_rad: ClockPsiRad | None = None
    """The manager's unwrapped mean phase at ``clock_t_s`` [rad], on which the slots are
    counted; it advances at ``omega_n`` of the design."""

    def _consistent(self) -> None:
        clock = (self.take_hop, self.clock_t_s, self.clock_psi_rad)
        if any(x is None for x in clock) and any(x is not None for x in clock):
            raise ValueError(f"take_hop={self.take_hop}, clock_t_s={self.clock_t_s}, "
                             f"clock_psi_rad={self.clock_psi_rad}: give all three or none")
        if self.take_hop is not None and self.take_hop >= len(self.hops):
            raise ValueError(f"take_hop={self.take_hop}: must be < len(hops)={len(self.hops)}")
        if len(self.slots) != len(self.hops):
            raise ValueError(f"slots has {len(self.slots)} items, hops {len(self.hops)}: "
                             "one slot per hop")
        if self.expires_s < self.issued_s:
            raise ValueError(f"expires_s={self.expires_s}: must be >= issued_s={self.issued_s}")
        check_hops(self.hops)
        for i in range(1, len(self.slots)):
            step, hop = self.slots[i] - self.slots[i - 1], self.hops[i]
            if not hop.min_step_slots <= step <= hop.max_step_slots:
                raise ValueError(
                    f"slots[{i}] - slots[{i - 1}]={step}: must be in [{hop.min_step_slots}, "
                    f"{hop.max_step_slots}] (hops[{i}] continuity)")


class SlotDenyReason(StrEnum):
    """Why a manager refused a request."""

    NO_SLOTS = "no_slots"
    """No feasible sequence in the request's window (the scheduler's refusal)."""
    SEARCH_CUT = "search_cut"
    """The search hit its bound before finding a sequence (ask with a smaller window)."""
    NOT_MY_NODE = "not_my_node"
    """A hop's node belongs to another manager."""
    ALREADY_HOLDS = "already_holds"
    """The vehicle holds a grant of this manager: release it before asking anew."""
    STALE_REQUEST = "stale_request"
    """A request id below the vehicle's last one (a late duplicate)."""
    GRANT_ENDED = "grant_ended"
    """A repeated request whose grant has ended since (released, revoked or expired)."""
    BAD_REQUEST = "bad_request"
    """The scheduler refused the request's values (``detail`` says which)."""
    OVERLOADED = "overloaded"
    """The manager holds its most vehicles."""


class SlotDenyMsg(MessageHeader, frozen=True, kw_only=True):
    """A refused request (manager -> agent), key ``kv2x/<net>/slot_deny/<manager>/<vehicle>``."""

    vehicle_id: Id
    manager_id: Id
    request_id: RequestId
    reason: SlotDenyReason
    detail: Detail = ""
    t_s: ClockS
    """Manager clock when it refused [s]."""


class SlotConfirmMsg(MessageHeader, frozen=True, kw_only=True):
    """The vehicle takes its tentative grant (agent -> manager), key
    ``kv2x/<net>/slot_confirm/<manager>/<vehicle>``."""

    vehicle_id: Id
    manager_id: Id
    grant_id: GrantId
    t_s: ClockS


class SlotReleaseMsg(MessageHeader, frozen=True, kw_only=True):
    """The vehicle gives its grant back (it left the boxes, or asks anew), key
    ``kv2x/<net>/slot_release/<manager>/<vehicle>``."""

    vehicle_id: Id
    manager_id: Id
    grant_id: GrantId
    t_s: ClockS


class SlotRevokeReason(StrEnum):
    """Why a grant ended (or is not held)."""

    RELEASED = "released"
    """The vehicle released it (the acknowledgement of a :class:`SlotReleaseMsg`)."""
    EXPIRED = "expired"
    """Tentative and not confirmed by ``expires_s``."""
    HELD_TOO_LONG = "held_too_long"
    """Confirmed, but held longer than the manager's hold limit."""
    AGENT_GONE = "agent_gone"
    """The vehicle's agent disappeared (liveliness token withdrawn)."""
    REVOKED = "revoked"
    """Taken back by the manager (e.g. an operator, or a missed slot)."""
    UNKNOWN_GRANT = "unknown_grant"
    """A confirm or release of a grant this vehicle does not hold here."""


class SlotRevokeMsg(MessageHeader, frozen=True, kw_only=True):
    """A grant ended (manager -> agent), key ``kv2x/<net>/slot_revoke/<manager>/<vehicle>``;
    its slots are free again."""

    vehicle_id: Id
    manager_id: Id
    grant_id: GrantId
    reason: SlotRevokeReason
    t_s: ClockS
    """Manager clock when the grant ended [s]."""


# --------------------------------------------------------------------------------------------
# The plant's lockstep link to the roadside wave-slot manager (``kuramoto-slots``,
# :mod:`infrastructure.slots.wave_node`): keys ``kv2x/<net>/<kind>/<manager>/<plant>``, the
# plant sends ``wave_tick`` and ``wave_admit``, the manager answers each with one ``wave_ack``.

MAX_WAVE_ROWS: Final = 4096
"""Most vehicles one tick describes (the plant's active vehicles)."""
MAX_WAVE_LINK_BYTES: Final = 1 << 20
"""Largest tick payload [bytes] (a row is about 50 bytes; the receivers' limit)."""

VehicleIndices = Annotated[
    tuple[Annotated[int, msgspec.Meta(ge=0, le=MAX_INDEX)], ...],
    msgspec.Meta(max_length=MAX_WAVE_ROWS),
]
SegmentIndices = Annotated[
    tuple[Annotated[int, msgspec.Meta(ge=0, le=MAX_INDEX)], ...],
    msgspec.Meta(max_length=MAX_WAVE_ROWS),
]
Positions = Annotated[tuple[PositionM, ...], msgspec.Meta(max_length=MAX_WAVE_ROWS)]
Speeds = Annotated[tuple[SpeedMps, ...], msgspec.Meta(max_length=MAX_WAVE_ROWS)]
RouteIndices = Annotated[
    tuple[Annotated[int, msgspec.Meta(ge=-1, le=MAX_INDEX)], ...],
    msgspec.Meta(min_length=1, max_length=MAX_SLOT_HOPS),
]
RowSlots = Annotated[tuple[Slot | None, ...], msgspec.Meta(max_length=MAX_WAVE_ROWS)]
Granted = Annotated[tuple[tuple[Id, GrantId], ...], msgspec.Meta(max_length=MAX_WAVE_ROWS)]


class WaveTickMsg(MessageHeader, frozen=True, kw_only=True):
    """One lockstep step of the plant for the wave-slot manager (plant -> manager), key
    ``kv2x/<net>/wave_tick/<manager>/<plant>``, sent once the agents' commands of ``step`` are
    in: the vehicles that left since the last tick (``gone``, forgotten first), every observed
    vehicle in the plant's order (parallel tuples: plant index, segment index, position [m],
    speed [m/s]; ``entered``: the indices that entered a segment at this step) and the mean
    phase of the step's commands at ``t_next_s`` (None: no command carried one). The manager
    moves the entered vehicles on, answers the step's re-grant requests in the rows' order,
    publishes the grants, observes ``psi_rad`` and acknowledges (:class:`WaveAckMsg`)."""

    manager_id: Id
    plant_id: Id
    step: StepIndex
    t_s: TimeS
    t_next_s: TimeS
    gone: VehicleIndices = ()
    ids: VehicleIndices = ()
    seg: SegmentIndices = ()
    s_m: Positions = ()
    v_mps: Speeds = ()
    entered: VehicleIndices = ()
    psi_rad: ClockPsiRad | None = None

    def _consistent(self) -> None:
        n = len(self.ids)
        for name in ("seg", "s_m", "v_mps"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} items, ids {n}: one "
                                 "per observed vehicle")
        if self.t_next_s < self.t_s:
            raise ValueError(f"t_next_s={self.t_next_s}: must be >= t_s={self.t_s}")
        if not set(self.entered) <= set(self.ids):
            raise ValueError(f"entered={list(self.entered)[:8]}: every one must be in ids")


class WaveAdmitMsg(MessageHeader, frozen=True, kw_only=True):
    """The plant's entry gate asks for the head of an entry queue (plant -> manager), key
    ``kv2x/<net>/wave_admit/<manager>/<plant>``: may vehicle ``vehicle`` (plant index) of
    ``route`` (segment indices) and ``route_moves`` (the movement into each; -1 on the entry
    segment) enter now, at ``t_s``? The head has passed the plant's entry clearance; the
    answer (:class:`WaveAckMsg` ``admitted``) holds its slots if true."""

    manager_id: Id
    plant_id: Id
    step: StepIndex
    t_s: TimeS
    vehicle: Annotated[int, msgspec.Meta(ge=0, le=MAX_INDEX)]
    route: RouteIndices
    route_moves: RouteIndices

    def _consistent(self) -> None:
        if len(self.route) != len(self.route_moves):
            raise ValueError(f"route has {len(self.route)} items, route_moves "
                             f"{len(self.route_moves)}: one movement per segment")
        if self.route[0] < 0:
            raise ValueError(f"route[0]={self.route[0]}: the entry segment must be >= 0")


class WaveAckMsg(MessageHeader, frozen=True, kw_only=True):
    """The manager's answer to one :class:`WaveTickMsg` or :class:`WaveAdmitMsg` (manager ->
    plant), key ``kv2x/<net>/wave_ack/<manager>/<plant>``; ``reply_seq`` is the ``seq`` of
    the message answered (``admit`` true: a :class:`WaveAdmitMsg`), sent after every grant of
    the step. A tick's answer names the grants it sent (``granted``: vehicle id, grant id),
    the slot each row's vehicle holds on its segment (``slots``, one per tick row; None: none)
    and the manager's clock after the step (``clock_t_s``, ``clock_psi_rad``; None before it
    started); an admission's says ``admitted``."""

    manager_id: Id
    plant_id: Id
    step: StepIndex
    reply_seq: Int64
    admit: bool = False
    admitted: bool = False
    granted: Granted = ()
    slots: RowSlots = ()
    clock_t_s: ClockS | None = None
    clock_psi_rad: ClockPsiRad | None = None

    def _consistent(self) -> None:
        if (self.clock_t_s is None) != (self.clock_psi_rad is None):
            raise ValueError(f"clock_t_s={self.clock_t_s}, clock_psi_rad="
                             f"{self.clock_psi_rad}: give both or none")
        if self.admit and (self.granted or self.slots):
            raise ValueError("an admission's answer carries no grants or slots")
