"""Half-wave slots as a resource (pure numpy): the scheduler of ``--controller kuramoto-slots``.

The paper's servicing offsets (0 for one road, pi for the crossing one) split the instants of a
box half a wave apart into a fixed alternation: a road may use every other one, even while the
crossing road is idle. Here every half-wave instant is a slot that any approach may take.

The clock. The controller runs the paper's Kuramoto lock on the *half-wave clock*
(:func:`half_wave_design`): wavelength ``lambda / 2``, natural frequency ``2 omega_n``, offsets
``2 phi_p`` (so a road's 0 and the crossing road's pi both become 0). Its crests at a stop line
are the half-wave instants of the paper's design, a vehicle per crest is a vehicle every half
wave, and two vehicles on consecutive crests of crossing roads are exactly the paper's crossing
pair: ``lambda / 2`` apart, so their post-encroachment time is the design gap
``g = (lambda/2 - S)/v_d`` (eq. grDef). Nothing in the phase design separates crossing flows any
more; the scheduler does.

The scheduler: **earliest feasible entry crest, first come first served**. A vehicle at the head
of an entry queue asks whenever it is near its entry point (:data:`ADMIT_RULE` ``"wave"``: its
first candidate is the first crest it reaches at its stop line, :data:`ADMIT_REACH_SPEED_MPS`; the
old ``"crest"`` rule asked only while a crest passed it); its slots along the route follow from
the controller's own rules (:func:`agent.safety.slot_reservation.route_slots`, on the half-wave
clock). It is granted the earliest shift ``d = d0 .. max_defer_waves`` of that sequence such that

* **segment**: no other grant holds a slot of a segment of its route within ``lane_sep - 1``
  slots (one vehicle per ``lane_sep`` crests on a lane, :func:`lane_separation`: the headway,
  and a bumper-to-bumper time gap of at least ``g``);
* **box**: no other grant crosses a box of its route at the same instant (every pair of
  movements of a grid box but two right turns conflicts, so an instant is exclusive);
* **order**: on its entry segment it comes after every vehicle admitted there before
  (``d0``: a single lane cannot be overtaken);
* **entry spacing** (:data:`~agent.safety.wave_slot_book.SPACE_ENTRIES`): on a segment that
  starts at a box it enters ``lane_sep`` box instants or more from every other vehicle there
  (with link waves the slot rule alone let a vehicle in one instant behind another);
* **spacing along it** (:mod:`agent.safety.wave_link_spacing`): on their minimum-jerk plans two
  vehicles of a segment keep the lane's need at every speed, not at ``v_d`` only (link waits).

Granted with ``d > 0`` the vehicle enters now and falls ``d`` crests back on its entry segment
(the tracker slows it); :meth:`take_entry_phase` gives the controller the phase of the granted
crest, so the vehicle rides the crest it was granted, not the one nearest to it (a slow vehicle
entering behind a slow leader would otherwise be reset onto a later, ungranted crest). With no
shift feasible it waits outside (counted).

With link waves (``max_link_waves`` > 0) each next hop may also take up to that many crests
after its nominal one (the vehicle slows on the link): the search
(:mod:`agent.safety.wave_slot_book`) then grants either the lexicographically earliest sequence
(:data:`LINK_WAVE_COST` None: any link wait that saves an entry crest) or the **least-cost
sequence** (a number ``c``: least entry shift plus ``c`` crests per crest waited on a link).

Where the entry wait comes from (issue 22; calibration seeds 1000003-1000010 of paper-safe,
``bench/replay_wave_slots.py``, the scheduler without the plant): the boxes' instants are
exclusive and 1.61 s apart (``(lambda/2)/v_d`` against the least ``g + S/v_d`` = 1.58 s a
crossing pair needs), and at 750 veh/h per entry 66-82 % of them are taken (seed 1000004),
so even a vehicle free to wait up to 3 crests on every link waits 3.0 s (asking and shift; 5.1 s
under the shipped rule) for its first box, whose instants the vehicles from upstream entries
took 10-20 s before it asked; reserving each hop only on entering it (first boxes first; an
experiment, not shipped) cut that to 1.0 s with 3.0 s waited on links instead, but in the
plant it missed crests and re-granted in cascades (626 re-grants on seed 1000003).

What it knows: the mean phase the controller used each step, each vehicle's route and the grants
(entry gate of the in-process plant, as :class:`~agent.safety.slot_reservation.SlotReservation`).
A grant is held for good (slots are instants: a slot in the past frees itself).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from agent.arrays import FloatArray, IntArray
from agent.coordination.phase import TWO_PI
from agent.design.network import Network
from agent.safety.entry_reach import reach_time_s
from agent.safety.slot_reservation import SlotReservation, route_slots
from agent.safety.wave_clock import scenario_lane_sep
from agent.safety.wave_link_spacing import LinkSpacing
from agent.safety.wave_slot_book import WaveSlotBook
from agent.safety.wave_slot_box import BOX_HOLD_TAIL_M, BoxHold, hold_tail_m, in_box_mask
from agent.scenario.canonical import scenario_tracker_params

if TYPE_CHECKING:
    from agent.design.network_design import Design
    from agent.scenario.model import Scenario

#: Shifts of the entry crest tried before a vehicle waits outside. Chosen on calibration seeds
#: 1000003-1000006 of paper-safe (``bench/tune_wave_slots.py``, docs/results/wave_slots.md): mean
#: delay 41.1-41.5 / 40.1-41.1 / 40.1-40.8 s/km at 3 / 5 / 8 (crest rule); 7 under the reach
#: admission (:data:`ADMIT_REACH_SPEED_MPS`, whose first crest is about 2 crests earlier; seeds
#: 1000003-1000010: entry delay 7.61 / 7.59 / 7.81 s, fuel 11.40 / 11.18 / 11.09 g at 5 / 7 / 10).
MAX_DEFER_WAVES = 7
#: Extra crests a vehicle may be granted on a link by slowing on it (0: none), for a scenario
#: without a design gap (the paper preset). Without the box hold (:data:`HOLD_THROUGH_BOX`)
#: link waits brought the least PET under g (vehicles braking *in the box* for a wait on their
#: next link); with it, the book's entry spacing
#: (:data:`~agent.safety.wave_slot_book.SPACE_ENTRIES`) and the agents' :func:`box_hold_for`
#: they keep g on both presets (paper, three link waves: least PET 0.417-0.421 s on
#: development seeds 0-1 and calibration seeds 1000003-1000004), but cost the paper preset
#: about 0.7 g of fuel for 1 s/km: 0 there (docs/results/wave_slots.md, "Link waits at the
#: design speed", "Link waits on every preset"). Scenarios with a design gap:
#: :data:`GAP_DESIGN_LINK_WAVES`.
MAX_LINK_WAVES = 0
#: Link waves and reach acceleration of a scenario that asks the design for a gap
#: (``design.target_gap_s``, as paper-safe), with :data:`~agent.safety.wave_clock.
#: GAP_DESIGN_SPEED_MARGIN`. Calibration seeds 1000003-1000010 of paper-safe (entry delay /
#: fuel / least PET; docs/results/wave_slots.md, "Session 12 (u17)"): 0 waves, 0.75 m/s^2,
#: margin 0.03 (the old defaults) 7.69 s / 11.10 g / 1.031 s; margin 0.005: 3 waves, 1 m/s^2
#: 4.90 / 11.82 / 1.008 (shipped); 2 waves 5.05 / 11.76; 3 waves, 0.75 m/s^2 5.29 / 11.76.
GAP_DESIGN_LINK_WAVES = 3
GAP_DESIGN_REACH_ACCEL_MPS2 = 1.0
#: How the admission search weighs a crest waited on a link against a crest of entry shift:
#: None, the lexicographically earliest sequence (earliest entry crest, then the earliest at
#: each next box: any link wait that saves an entry crest is taken); a number ``c``, the
#: **least-cost sequence** (:meth:`~agent.safety.wave_slot_book.WaveSlotBook._least_cost`:
#: least entry shift plus ``c`` times the link waits). Only read with ``max_link_waves > 0``.
#: Measured (``--link-waves E --link-cost 1.5``, seeds as above): E = 1: 7.44 s / 30.0 s/km /
#: 11.12 g / 1.014 s; E = 2: 7.35 / 29.9 / 11.12 / 0.992 (under g). A link wait is taken only
#: where it saves two entry crests, so few are (0.1 s per vehicle in
#: ``bench/replay_wave_slots.py``, against 0.7 s lexicographic): a small gain for a thinner PET
#: margin: on development seeds 0-9 of paper-safe E = 1 gave 7.19 s / 29.4 s/km / 11.02 g and
#: a least PET of 0.999 s (7.60 / 30.1 / 11.00 / 1.030 without), and on the paper preset (g =
#: 0.4 s, seeds 0-1) 0.357 s (0.417 without); the lowest pairs there mostly had no link wait
#: of their own (vehicles near a slowing one). A link wait is not safe by construction with
#: today's tracker, so off (None, with no link waves).
LINK_WAVE_COST: float | None = None
#: How the head of an entry link is admitted: ``"crest"``, only while a crest passes its
#: position (a head driving at the crests' speed is passed by none, so it brakes for the
#: admission point until one does); ``"wave"``, whenever it asks, from the crest
#: :meth:`WaveSlotReservation.wave_slots` names (:data:`ADMIT_LEAD_CRESTS`). ``"wave"``, chosen
#: on calibration seeds 1000003-1000010 of paper-safe (``bench/decompose_wave_slots.py``,
#: docs/results/wave_slots.md), with the entry links asked from their drivers' braking onset
#: (``simulator_bridge.runs.kuramoto_episode.widen_entry_zone``) and lead 0: mean entry delay
#: 13.15 -> 9.97 s, delay 41.5 -> 35.0 s/km, energy-neutral fuel 14.39 -> 11.26 g, least PET
#: 1.024 -> 1.027 s, no collision, conflict, headway violation or re-grant.
ADMIT_RULE = "wave"
#: Under the ``"wave"`` admission, the head's first candidate crest, counted ahead of the
#: crest at or just ahead of it (the one whose passage at the entry start is the latest at or
#: before the asking instant): 0, that crest (the vehicle catches up at most ``lambda/2`` over
#: its entry segment); 1, the one after it (up to ``lambda``); -1, the crest just behind it (it
#: falls back up to ``lambda/2``). 0, chosen on the calibration seeds above: -1 / 0 / 1 / 2 gave
#: 38.3 / 35.0 / 31.7 / 58.0 s/km, 11.60 / 11.26 / 11.26 / 13.74 g, 0 / 0 / 0 / 61 re-grants
#: (lead 2 on two seeds); on development seeds 0-2 lead 1 fell under g once (seed 2: least
#: PET 0.987 s, 68.3 s/km), so 0.
ADMIT_LEAD_CRESTS = 0
#: Under the ``"wave"`` admission, the head's first candidate is instead the first crest it can
#: reach at its stop line driving its entry segment at up to this cruise speed [m/s] (the
#: presets' 50 km/h limit, the tracker's ``v_max``), speeding up from and braking back to
#: ``v_d`` at :data:`ADMIT_REACH_ACCEL_MPS2` (:func:`agent.safety.entry_reach.reach_time_s`);
#: None (or ``admit_reach_mps=0``): the :data:`ADMIT_LEAD_CRESTS` rule. Chosen on calibration
#: seeds (docs/results/wave_slots.md): paper-safe 1000003-1000010, defer 7, 0.75 / 1 m/s^2:
#: entry delay 7.69 / 7.59 s (lead rule 9.97), 30.3 / 30.1 s/km (35.0), fuel 11.10 / 11.18 g
#: (11.26); paper 1000003-1000006: fuel 11.74 / 12.01 g (11.64), so 0.75.
ADMIT_REACH_SPEED_MPS: float | None = 50.0 / 3.6
ADMIT_REACH_ACCEL_MPS2 = 0.75
#: Whether a vehicle crosses its box without braking (:mod:`agent.safety.wave_slot_box`): from
#: its stop line until its rear has left the box its acceleration is kept at or above 0, so
#: that a vehicle granted a later crest on its next link (a link wait) slows on the link, not
#: in the box, where it held the conflict zone up to 0.06 s longer than its slot allows (every
#: crossing pair under 1.035 s on calibration seed 1000003 with two link waves). None: on
#: whenever link waves are (``max_link_waves`` > 0: the protection comes with the feature
#: that needs it); True / False: always / never (measurements).
HOLD_THROUGH_BOX: bool | None = None
#: Whether the box hold lasts ``lane_sep`` half waves longer (:func:`~agent.safety.
#: wave_slot_box.hold_tail_m`): until the vehicle behind on the same path, on its crest, has
#: left its box too, so that the car-following rule cannot brake it at its line for a
#: leader's link wait. Off: the paper preset's sub-g pairs were followers entering a link one
#: instant behind a slower leader, which the book's entry spacing
#: (:data:`~agent.safety.wave_slot_book.SPACE_ENTRIES`) rules out (development seed 0, three
#: link waves: no pair under 0.405 s with the spacing alone), and the longer hold leaves a
#: vehicle too little link to slow on: calibration seed 1000003 of paper-safe, three link waves
#: and a 2 m/s^2 reach admission, 291 re-grants and 9 unsafe events with it, none without
#: (docs/results/wave_slots.md, "Link waits on every preset").
HOLD_FOR_FOLLOWER = False


def scenario_link_waves(scenario: Scenario) -> int:
    """:data:`GAP_DESIGN_LINK_WAVES` for a scenario with a design gap, else
    :data:`MAX_LINK_WAVES`."""
    return MAX_LINK_WAVES if scenario.design.target_gap_s is None else GAP_DESIGN_LINK_WAVES


def scenario_reach_accel_mps2(scenario: Scenario) -> float:
    """:data:`GAP_DESIGN_REACH_ACCEL_MPS2` for a scenario with a design gap, else
    :data:`ADMIT_REACH_ACCEL_MPS2`."""
    gap = scenario.design.target_gap_s
    return ADMIT_REACH_ACCEL_MPS2 if gap is None else GAP_DESIGN_REACH_ACCEL_MPS2


def holds_box(max_link_waves: int, hold_box: bool | None = HOLD_THROUGH_BOX) -> bool:
    """Whether a scheduler with ``max_link_waves`` keeps crossing vehicles from braking in the
    box (:data:`HOLD_THROUGH_BOX`; None: with link waves)."""
    return max_link_waves > 0 if hold_box is None else bool(hold_box)


def box_hold_for(
    scenario: Scenario, dsg_half: Design, max_link_waves: int | None = None
) -> BoxHold | None:
    """The box hold an agent process applies to its own vehicle under ``kuramoto-slots``
    (:class:`~agent.safety.wave_slot_box.BoxHold`, the rule of :meth:`WaveSlotReservation.
    box_hold_mask` that the in-process run applies to every vehicle): None unless the shipped
    scheduler (:func:`holds_box` at ``max_link_waves``, None: :func:`scenario_link_waves`, and
    :data:`HOLD_THROUGH_BOX`) holds the box. The jerk bound is the scenario's tracker's, the
    one the in-process run's controller uses."""
    waves = scenario_link_waves(scenario) if max_link_waves is None else max_link_waves
    if not holds_box(waves, HOLD_THROUGH_BOX):
        return None
    sep = scenario_lane_sep(scenario, dsg_half) if HOLD_FOR_FOLLOWER else 0
    return BoxHold(dsg_half.network, dsg_half.wavelengths_m, sep, scenario.sim.dt_s,
                   scenario_tracker_params(scenario).jerk_max_mps3)


class WaveSlotReservation(WaveSlotBook, SlotReservation):
    """The half-wave slot scheduler (module docstring). Built on the half-wave design's
    offsets, wavelengths and ``omega_n``; ``observe`` and ``psi_at`` as its base.

    Each held slot is a lane record ``(order key, slot)`` on its segment (the order key says
    who is ahead on a single lane: the admission count on an entry segment, the box instant at
    which the vehicle enters any other segment) and, if the segment ends at a box, that box's
    instant."""

    def __init__(
        self,
        network: Network,
        offsets_rad: np.ndarray,
        wavelength_m: float | np.ndarray,
        omega_rad_s: float,
        dt_s: float,
        *,
        lane_sep: int = 1,
        max_defer_waves: int = MAX_DEFER_WAVES,
        max_link_waves: int = MAX_LINK_WAVES,
        max_checks: int = 20_000,
        link_wave_cost: float | None = LINK_WAVE_COST,
        admit_rule: str | None = None,
        admit_lead: int | None = None,
        admit_reach_mps: float | None = None,
        admit_reach_accel_mps2: float | None = None,
        link_spacing: LinkSpacing | None = None,
    ) -> None:
        super().__init__(
            offsets_rad, wavelength_m, network.length_m, network.move_length_m, omega_rad_s,
            dt_s, max_defer_waves,
        )
        self._init_book(network.downstream, lane_sep, max_link_waves, max_checks,
                        upstream=network.upstream)
        self.link_spacing = link_spacing
        if link_wave_cost is not None and not (math.isfinite(link_wave_cost)
                                               and link_wave_cost >= 0.0):
            raise ValueError(f"link_wave_cost must be finite and >= 0 or None, "
                             f"got {link_wave_cost!r}")
        self.link_wave_cost = None if link_wave_cost is None else float(link_wave_cost)
        rule = ADMIT_RULE if admit_rule is None else admit_rule
        if rule not in ("crest", "wave"):
            raise ValueError(f"admit_rule must be 'crest' or 'wave', got {rule!r}")
        self.admit_rule = rule
        lead = ADMIT_LEAD_CRESTS if admit_lead is None else int(admit_lead)
        if lead < -1:
            raise ValueError(f"admit_lead must be >= -1, got {admit_lead!r}")
        self.admit_lead = lead
        reach = ADMIT_REACH_SPEED_MPS if admit_reach_mps is None else float(admit_reach_mps)
        if reach is not None and not reach >= 0.0:
            raise ValueError(f"admit_reach_mps must be >= 0 (0: off), got {admit_reach_mps!r}")
        #: (cruise speed [m/s], acceleration [m/s^2]) of the reach rule (None: the lead rule)
        acc = ADMIT_REACH_ACCEL_MPS2 if admit_reach_accel_mps2 is None \
            else float(admit_reach_accel_mps2)
        if not (math.isfinite(acc) and acc > 0.0):
            raise ValueError(f"admit_reach_accel_mps2 must be finite and > 0, "
                             f"got {admit_reach_accel_mps2!r}")
        self.admit_reach = None if not reach else (reach, acc)
        #: the crossing rule of :data:`HOLD_THROUGH_BOX` (:attr:`holds_box` reads it)
        self.hold_box: bool | None = HOLD_THROUGH_BOX
        #: the longer hold of :data:`HOLD_FOR_FOLLOWER` (:meth:`box_hold_mask` reads it)
        self.hold_for_follower = HOLD_FOR_FOLLOWER
        self._admissions = 0
        self.regrants = 0
        self.regranted_vehicles: set[int] = set()
        self.link_waits = 0
        #: Re-grants of a slow crossing (:meth:`regrant` with ``extra``), and repeated misses of
        #: one that kept its crest
        self.slow_crossings = 0
        self.slow_kept = 0
        self._last_prune = -math.inf

    @property
    def holds_box(self) -> bool:
        """Whether the episode's control keeps a crossing vehicle from braking in the box
        (:data:`HOLD_THROUGH_BOX`; None: with link waves)."""
        return holds_box(self.max_link_waves, self.hold_box)

    def box_hold_mask(self, s_m: FloatArray, seg: IntArray, move: IntArray) -> np.ndarray:
        """The vehicles (front at ``s_m`` on ``seg``, entered by movement ``move``) the box
        hold keeps from decelerating this step (:func:`~agent.safety.wave_slot_box.
        in_box_mask`, over :func:`~agent.safety.wave_slot_box.hold_tail_m` with
        :data:`HOLD_FOR_FOLLOWER`); none unless :attr:`holds_box`."""
        if not self.holds_box:
            return np.zeros(np.shape(seg), dtype=bool)
        tail = (hold_tail_m(self.wavelengths_m, self.lane_sep) if self.hold_for_follower
                else BOX_HOLD_TAIL_M)
        return in_box_mask(s_m, seg, move, self.segment_length_m, self.move_length_m, tail)

    def design_speed_mps(self, segment: int) -> float:
        """The design speed on ``segment``, ``omega_n lambda_p / 2 pi`` [m/s]."""
        return self.omega_rad_s * float(self.wavelengths_m[segment]) / TWO_PI

    def phase(self, vehicle_id: int, segment: int, t_s: float) -> float | None:
        """The phase [rad] (segment frame, unwrapped) at ``t_s`` of the crest granted to the
        vehicle on ``segment``: ``Psi(t) - 2 pi k`` (None without a grant there)."""
        k = self.slot_of(vehicle_id, segment)
        psi = self.psi_at(t_s)
        if k is None or psi is None:
            return None
        return psi - TWO_PI * k

    # ------------------------------------------------------------------ lifecycle
    def admit(self, vehicle_id: int, route: IntArray, route_moves: IntArray, t_s: float) -> bool:
        """Whether the vehicle of ``route`` may enter now (a crest passes its entry point and
        the search finds slots with an entry shift up to ``max_defer_waves``); if so they are
        held and :meth:`phase` gives its crests."""
        vid = int(vehicle_id)
        crest = (self.crest_slots(route, route_moves, t_s) if self.admit_rule == "crest"
                 else self.wave_slots(route, route_moves, t_s))
        if crest is None:
            return False
        k, base = crest
        segs = [seg for seg, _ in base]
        incs = [0] + [b[1] - a[1] for a, b in zip(base, base[1:], strict=False)]
        order = float(self._admissions)
        hi = k + self.max_defer_waves
        cost = self.link_wave_cost
        slots = (self._search(vid, segs, incs, 0, k, hi, order)
                 if cost is None or not self.max_link_waves
                 else self._least_cost(vid, segs, incs, k, hi, order, cost))
        if slots is None:
            self.slot_taken += 1
            return False
        self._admissions += 1
        self._incs[vid] = incs
        self._segs[vid] = segs
        self.grants.pop(vid, None)
        self._take(vid, segs, slots, 0, order)
        self.admitted += 1
        if slots[0] > k:
            self.deferred += 1
        if any(b - a > i for a, b, i in zip(slots, slots[1:], incs[1:], strict=False)):
            self.link_waits += 1
        self._prune(t_s)
        return True

    def wave_slots(
        self, route: IntArray, route_moves: IntArray, t_s: float
    ) -> tuple[int, list[tuple[int, int]]]:
        """The entry slot of a head asking at ``t_s`` (the time the crest at its position reaches
        the admission point: in that frame the head is at the entry start) and the route's
        slots from it (:func:`route_slots`): the crest that passed the start last at or before
        ``t_s`` (at or just ahead of the head), ``admit_lead`` crests further ahead (-1: the
        crest just behind it); under ``admit_reach`` the first crest it reaches at its stop line
        from ``v_d`` at the start (:func:`reach_time_s`). Before the controller has seen any
        vehicle the first one sets the wave (as :meth:`crest_slots`)."""
        entry = int(route[0])
        theta = float(self.offsets_rad[entry]) - TWO_PI * float(
            self.segment_length_m[entry]) / float(self.wavelengths_m[entry])
        if self._psi is None:
            self._psi, self._t_psi = theta, float(t_s)
        psi = self.psi_at(t_s)
        if psi is None:  # never: the clock was set just above
            raise RuntimeError("wave_slots: the half-wave clock has not started")
        u = (psi - theta) / TWO_PI  # crests past the start at t_s (fractional)
        k = math.floor(u + 1e-9) - self.admit_lead
        if self.admit_reach is not None:  # the first crest it reaches at its stop line
            v_d = self.design_speed_mps(entry)
            t_go = reach_time_s(float(self.segment_length_m[entry]), v_d, v_d,
                                max(self.admit_reach[0], v_d), self.admit_reach[1])
            at = (psi + self.omega_rad_s * t_go - float(self.offsets_rad[entry])) / TWO_PI
            k = math.ceil(at - 1e-9)
        return k, route_slots(
            k, route, route_moves, self.offsets_rad, self.wavelengths_m,
            self.segment_length_m, self.move_length_m,
        )

    def earliest_slot(
        self, segment: int, t_s: float, dist_m: float, v_mps: float, accel_mps2: float,
        v_max_mps: float,
    ) -> int | None:
        """The first crest of ``segment`` that a vehicle ``dist_m`` before its stop line at
        ``v_mps`` can reach: accelerating at ``accel_mps2`` up to ``v_max_mps`` (None before
        the clock has started)."""
        if accel_mps2 <= 0 or v_max_mps <= 0:
            raise ValueError(f"accel_mps2={accel_mps2!r} and v_max_mps={v_max_mps!r} must be > 0")
        d, v = max(0.0, float(dist_m)), min(max(0.0, float(v_mps)), v_max_mps)
        d_acc = (v_max_mps**2 - v**2) / (2.0 * accel_mps2)
        if d_acc >= d:
            t_go = (-v + math.sqrt(v * v + 2.0 * accel_mps2 * d)) / accel_mps2
        else:
            t_go = (v_max_mps - v) / accel_mps2 + (d - d_acc) / v_max_mps
        psi = self.psi_at(t_s + t_go)
        if psi is None:
            return None
        return math.ceil((psi - float(self.offsets_rad[segment])) / TWO_PI - 1e-9)

    def regrant(
        self, vehicle_id: int, segment: int, earliest: int | None = None, *, extra: int = 0,
        reach: int | None = None,
    ) -> list[int]:
        """The vehicle missed its crest on ``segment``: it and every vehicle after it on that
        lane (in lane order) give back their slots from ``segment`` on and take the earliest
        ones again, the vehicle's at least one crest later and not before ``earliest`` (what it
        can still reach, :meth:`earliest_slot`), each follower's no earlier than before (a
        single lane: none may overtake). Returns the re-granted vehicles, in order.

        A *slow crossing* (``extra`` > 0: the vehicle is too close to its stop line to reach the
        design speed there, :func:`slow_crossing_extra`) holds the ``extra`` box instants after
        its own too. It misses every crest (the controller's slot check asks for the design
        speed at the line), so a slow crossing that already holds as many and can still reach
        its stop line by the crest after its own (``reach``: the first crest at full
        acceleration; its extra instants cover that period) keeps its grant: it returns
        ``[vehicle]`` unchanged. Re-granting it one crest later on every miss held it before its
        stop line for good, and its lane behind it (development seed 2, 600 veh/h per entry)."""
        vid = int(vehicle_id)
        lane = self._lane.get(segment, {})
        h_v = self._hop_on(vid, segment)
        if h_v is None or (vid, h_v) not in lane:
            return []
        q0, k0 = lane[(vid, h_v)]
        extra = max(0, int(extra))
        if extra and self._extra.get((vid, h_v), 0) >= extra and reach is not None \
                and k0 + 1 >= int(reach):
            self.slow_kept += 1
            return [vid]
        lo = k0 + 1 if earliest is None else max(k0 + 1, int(earliest))
        todo = [(vid, h_v, q0, lo, extra)]
        seen = {vid}
        for q, u, h in sorted((q, u, h) for (u, h), (q, _k) in lane.items() if q > q0):
            if u not in seen:  # a route through the segment twice: its first visit after
                seen.add(u)
                todo.append((u, h, q, lane[(u, h)][1], self._extra.get((u, h), 0)))
        for u, h, _q, _k, _x in todo:
            self._release_from(u, h)
        out, self.moving_segment = [], segment  # already on it: no plan from its entry
        for u, h, q, lo, x in todo:
            segs, incs = self._segs[u], self._incs[u]
            slots = self._search(u, segs, incs, h, lo, lo + 400, q, extra0=x)
            if slots is None:  # the branching search ran out of tries: the linear one
                slots = self._search(u, segs, incs, h, lo, lo + 400, q, link_waves=0, extra0=x)
            if slots is None:  # 400 crests (10 min) of taken slots: never seen; stated loudly
                raise RuntimeError(f"no slots for vehicle {u} on segment {segment} from {lo}")
            self._take(u, segs, slots, h, q, x)
            out.append(u)
        self.regrants, self.moving_segment = self.regrants + 1, None
        self.regranted_vehicles.add(vid)
        if extra:
            self.slow_crossings += 1
        return out

    def forget(self, vehicle_id: int) -> None:
        """The vehicle left the network: its records go (its slots are in the past)."""
        vid = int(vehicle_id)
        self._release_from(vid, 0)
        self.grants.pop(vid, None)
        self._incs.pop(vid, None)
        self._segs.pop(vid, None)
        self._hop.pop(vid, None)

    def _prune(self, t_s: float) -> None:
        """Drop lane records far in the past (every 60 s)."""
        if t_s - self._last_prune < 60.0:
            return
        self._last_prune = t_s
        psi = self.psi_at(t_s)
        if psi is None:
            return
        horizon = psi / TWO_PI - 200.0
        for lane in self._lane.values():
            for key in [key for key, (_q, k) in lane.items() if k < horizon]:
                del lane[key]
        for key in [key for key in self._box if key[1] < horizon]:
            del self._box[key]

    def take_deferral(self, vehicle_id: int) -> int:
        """Always 0: the granted crest is set whole by :meth:`phase`."""
        return 0

    def report(self) -> dict[str, int]:
        """The counters of the summary's ``slot_reservation`` block."""
        out = super().report()
        out.update({
            "lane_sep": self.lane_sep, "max_defer_waves": self.max_defer_waves,
            "max_link_waves": self.max_link_waves, "link_waits": self.link_waits,
            "admit_on_wave": int(self.admit_rule == "wave"), "admit_lead": self.admit_lead,
            "regrants": self.regrants, "regranted_vehicles": len(self.regranted_vehicles),
            "slow_crossings": self.slow_crossings, "slow_crossings_kept": self.slow_kept,
        })
        return out


__all__ = [
    "ADMIT_LEAD_CRESTS", "ADMIT_REACH_ACCEL_MPS2", "ADMIT_REACH_SPEED_MPS", "ADMIT_RULE",
    "HOLD_FOR_FOLLOWER", "HOLD_THROUGH_BOX", "LINK_WAVE_COST", "MAX_DEFER_WAVES", "MAX_LINK_WAVES",
    "GAP_DESIGN_LINK_WAVES", "GAP_DESIGN_REACH_ACCEL_MPS2", "WaveSlotReservation", "holds_box",
    "box_hold_for", "scenario_link_waves", "scenario_reach_accel_mps2",
]
