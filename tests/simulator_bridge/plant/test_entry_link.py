"""The entry link (:mod:`simulator_bridge.plant.entry_link`) against closed forms: a vehicle held at
the admission point stops at it and loses the hold plus its braking and acceleration; a held
queue stands at Gipps' jam spacing; the link's safety checker; the summary keys."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from agent.controller.factory import tracker_params as factory_tracker_params
from agent.design.network_design import design
from agent.scenario.model import PAPER, Scenario, scenario_from_mapping
from simulator_bridge.plant.demand import Demand, generate_demand
from simulator_bridge.plant.entry_link import STOP_MARGIN_M, EntryLinks
from simulator_bridge.plant.fuel import SMALL_CAR_1L2_GASOLINE_LINE
from simulator_bridge.plant.grid import GridPlant
from simulator_bridge.runs.simulate import CONTROLLERS, grid_plant, run, summarize

LINK_M = 300.0
#: Crossing times are interpolated within a 0.1 s step; the stop ends within a step.
ATOL_S = 0.06
#: Gipps' (1981) effective size of the project's mean driver: 4.0 m body + 2.5 m margin [m].
JAM_SPACING_M = 6.5
#: How far short of it a follower comes to rest under 0.1 s updates of the Gipps speed [m].
JAM_OVERSHOOT_M = 0.3

SCEN = PAPER.model_copy(
    update={"demand": PAPER.demand.model_copy(update={"entry_link_length_m": LINK_M})}
)
DSG = design(SCEN)


def same_entry_demand(arrivals_s: list[float]) -> Demand:
    """Vehicles on the route of the paper demand's first vehicle, at ``arrivals_s``."""
    dem = generate_demand(DSG.network, SCEN.demand)
    n = len(arrivals_s)
    return Demand(
        np.asarray(arrivals_s, dtype=np.float64), np.repeat(dem.entry[:1], n),
        np.repeat(dem.routes[:1], n, axis=0), np.repeat(dem.route_moves[:1], n, axis=0),
        np.repeat(dem.route_length_m[:1], n),
    )


def link_of(plant: GridPlant) -> EntryLinks:
    assert plant.entry_link is not None
    return plant.entry_link


def drive(plant: GridPlant, accel_mps2: float, v_max: float) -> None:
    """One step: every admitted vehicle accelerates at ``accel_mps2`` up to ``v_max``."""
    v = plant.observe().v_mps
    a = np.where(v < v_max - 1e-9, accel_mps2, 0.0)
    plant.apply(accel_mps2=a)


def test_a_vehicle_held_at_the_admission_point_stops_there_and_loses_hold_plus_braking() -> None:
    t_arr = 2.0
    plant = grid_plant(SCEN, DSG, same_entry_demand([t_arr]), entry_link=True)
    link = link_of(plant)
    v_in = DSG.speed_mps
    l_e = float(DSG.network.length_m[int(plant.demand.entry[0])])
    t_free_line = t_arr + LINK_M / v_in  # unimpeded arrival at the admission point
    t_open = round(t_free_line + 20.0, 1)
    plant.entry_gate = lambda e, t: plant.t_s >= t_open - 1e-9  # (t: the crest time)
    accel = v_in / 10.0  # 0 -> v_in in exactly 100 steps
    y_max = -math.inf
    t_stop = math.nan
    while not plant.observe().ids.size:
        drive(plant, accel, v_in)
        if math.isfinite(link.y[0]):
            y_max = max(y_max, float(link.y[0]))
            if math.isnan(t_stop) and link.v[0] == 0.0:
                t_stop = plant.t_s
    t_adm = plant.t_s
    assert t_adm == pytest.approx(t_open, abs=1e-9)
    # it stopped at the line, never past it, and waited there
    y0 = float(link.admit_pos_m[0])
    assert y_max <= 0.0
    assert -STOP_MARGIN_M - 0.02 <= y0 <= -STOP_MARGIN_M + 0.1  # at rest by the line
    assert float(plant.x[0, 1]) == 0.0
    hold = t_adm - t_stop
    assert hold > 15.0
    # braking loss: the time to the stop minus the unimpeded time to the same point, between
    # an emergency stop (6 m/s^2) and a mean deceleration of 1 m/s^2
    decel_loss = t_stop - (t_arr + (LINK_M + y0) / v_in)
    assert v_in / (2 * 6.0) - ATOL_S <= decel_loss <= v_in / (2 * 1.0)
    # from rest at y0 - L_e, constant acceleration to v_in, then cruise to the stop line
    t_line = math.nan
    s_prev, t_prev = float(plant.x[0, 0]), plant.t_s
    while math.isnan(t_line):
        drive(plant, accel, v_in)
        if plant.hop[0] == 1:
            t_line = t_prev + (0.0 - s_prev) / v_in
        s_prev, t_prev = float(plant.x[0, 0]), plant.t_s
    delay = t_line - t_arr - (LINK_M + l_e) / v_in
    accel_loss = v_in / (2.0 * accel)
    assert delay == pytest.approx(hold + decel_loss + accel_loss - y0 / v_in, abs=ATOL_S)
    # fuel: at least the idle fuel of the hold, charged net of the link's cruise fuel
    idle_gps = float(SMALL_CAR_1L2_GASOLINE_LINE.fuel_rate_gps(np.zeros(1))[0])
    res = link.result(plant.demand.arrival_s)
    assert link.fuel_g[0] >= idle_gps * hold
    assert res.fuel_excess_g[0] > idle_gps * hold * 0.5
    assert res.free_s[0] == pytest.approx((LINK_M + y0) / v_in - y0 / SCEN.speed_limit_mps)


def test_an_unheld_vehicle_crosses_at_the_entry_speed_and_is_charged_nothing() -> None:
    plant = grid_plant(SCEN, DSG, same_entry_demand([0.0]), entry_link=True)
    link = link_of(plant)
    while not plant.observe().ids.size:
        plant.apply(accel_mps2=np.zeros(0))
    assert float(plant.x[0, 1]) == pytest.approx(DSG.speed_mps, abs=1e-9)
    res = link.result(plant.demand.arrival_s)
    assert 0.0 <= res.admit_pos_m[0] < DSG.speed_mps * plant.dt_s + 1e-9
    assert res.fuel_excess_g[0] == pytest.approx(0.0, abs=1e-9)
    assert res.brake_j[0] == 0.0
    t_line = plant.t_s - float(res.admit_pos_m[0]) / DSG.speed_mps
    assert t_line == pytest.approx(LINK_M / DSG.speed_mps, abs=1e-9)


def test_a_held_queue_stands_at_the_jam_spacing_then_discharges_safely() -> None:
    n = 8
    plant = grid_plant(SCEN, DSG, same_entry_demand([2.0 * k for k in range(n)]),
                       entry_link=True)
    link = link_of(plant)
    t_open = 150.0
    plant.entry_gate = lambda e, t: plant.t_s >= t_open  # (t: the crest time)
    while plant.t_s < t_open - 1.0:
        drive(plant, 1.5, DSG.speed_mps)
    e = int(plant.demand.entry[0])
    ids = link.on_link(e)
    assert ids == list(range(n))
    assert np.all(link.v[ids] < 1e-6)  # at rest (Gipps approaches its stop asymptotically)
    spacing = -np.diff(link.y[ids])
    # at Gipps' effective size, less what the 0.1 s speed updates overshoot the asymptotic stop
    # (JAM_OVERSHOOT_M), and never under the 6 m headway
    assert np.all(spacing <= JAM_SPACING_M + 1e-9)
    assert np.all(spacing >= JAM_SPACING_M - JAM_OVERSHOOT_M)
    assert link.queue_lengths()[e] == n
    while not plant.finished and plant.t_s < 600.0:
        drive(plant, 1.5, DSG.speed_mps)
    assert plant.finished
    rep = link.finish_report()
    assert rep["collisions"] == 0 and rep["headway_violations"] == 0
    assert rep["queue_max_veh"] == n
    gap = rep["min_front_gap_m"]
    assert isinstance(gap, float) and gap >= 6.0


def test_the_link_checker_counts_a_collision_and_a_headway_violation() -> None:
    plant = grid_plant(SCEN, DSG, same_entry_demand([0.0, 0.0]), entry_link=True)
    link = link_of(plant)
    e = int(plant.demand.entry[0])
    link._on[e] = [0, 1]
    link._lay = None  # the links changed: the kept layout goes (as update() does)
    link.y[0], link.y[1] = -100.0, -103.0  # 3 m front to front: a 4 m body overlaps
    link._check(plant, plant.rearmost())
    link.y[1] = -105.0  # 5 m: no overlap, under the 6 m headway
    link._on[e] = [0, 1]
    rep = link.report
    assert rep.collisions == 1 and rep.headway_violations == 1
    link.report._head_pairs.clear()
    link._check(plant, plant.rearmost())
    assert rep.collisions == 1 and rep.headway_violations == 2


def short() -> Scenario:
    return scenario_from_mapping({
        "name": "short-entry-link",
        "demand": {"rate_veh_h": 600, "duration_s": 60, "seed": 4, "entry_link_length_m": 400},
        "sim": {"drain_s": 150},
        "metrics": {"first_vehicle": 1, "last_vehicle": 40},
        # a small signal-plan search: this test is about the entry link, not the tuning
        "baseline": {"offset_sweeps": 0, "calibration_seed_count": 1, "search_cycle_step_s": 40},
        "supervisor": {"slot_reservation": True},
    })


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_every_controller_reports_the_entry_keys_and_keeps_the_invariant(
    controller: str, tmp_path: Path
) -> None:
    s = summarize(run(short(), controller, record=False, plan_cache_dir=str(tmp_path)))
    assert isinstance(s["entry_delay_s_mean"], float)
    assert s["entry_delay_s_mean"] > -1.0  # nobody gains time before the first box
    assert isinstance(s["entry_queue_max_veh"], int)
    # (slightly negative possible: a vehicle slowed behind its leader burns less per metre)
    assert isinstance(s["entry_fuel_g_mean"], float) and s["entry_fuel_g_mean"] > -0.5
    link = s["entry_link"]
    assert isinstance(link, dict) and link["length_m"] == 400
    for key in ("collisions", "headway_violations", "conflicts"):
        assert s[key] == 0, (controller, key, s.get("first_events"))
    assert link["collisions"] == 0 and link["headway_violations"] == 0
    assert s["vehicles_counted"] == 40


def test_a_kuramoto_vehicle_admitted_from_rest_reaches_its_slot() -> None:
    """The tracker takes a vehicle over at its actual speed (here 0, held at the line) and
    brings it to the entry's stop line on the slot its crest gave it, at ``v_d``."""
    from agent.controller.kuramoto import CoordinationParams, KuramotoController
    from simulator_bridge.runs.simulate import (
        SlotTally,
        attach_slot_reservation,
        kuramoto_control,
    )

    scen = SCEN.model_copy(update={"supervisor": SCEN.supervisor.model_copy(
        update={"slot_reservation": True})})
    dsg = design(scen)
    dem = same_entry_demand([1.0])
    plant = grid_plant(scen, dsg, dem, entry_link=True)
    link = link_of(plant)
    reservation = attach_slot_reservation(plant, scen, dsg, dem)
    assert reservation is not None
    t_open = 60.0
    plant.entry_gate = lambda e, t: plant.t_s >= t_open  # (t: the crest time)
    kur = KuramotoController(CoordinationParams.from_design(dsg, plant.dt_s),
                             factory_tracker_params(scen), dsg.offsets_rad)
    slots = SlotTally()
    ctrl = kuramoto_control(kur, slots, None, None, reservation, link.take_phase_lag)
    e = int(dem.entry[0])
    l_e = float(dsg.network.length_m[e])
    v_c = dsg.omega_rad_s * float(dsg.wavelengths_m[e]) / (2 * math.pi)
    t_line = math.nan
    s_prev = t_prev = v_line = math.nan
    for k in range(int(200 / plant.dt_s)):
        obs = plant.observe()
        cmd = ctrl(obs, k)
        if obs.ids.size:
            s_prev, t_prev, v_line = float(obs.s_m[0]), obs.t_s, float(obs.v_mps[0])
        plant.apply(jerk_mps3=cmd.jerk_mps3)
        if plant.hop[0] == 1:
            t_line = t_prev + (0.0 - s_prev) / max(v_line, 1e-9)
            break
    y0 = float(link.admit_pos_m[0])
    t_adm = float(plant.t_admit[0])
    assert t_adm >= t_open
    assert float(link.v[0]) < 0.1  # taken over (nearly) at rest
    assert -STOP_MARGIN_M - 0.02 <= y0 <= 0.0
    assert link.held[0]
    # the crest that admitted it is behind it by the distance it loses accelerating to v_c
    # at catch_up_accel_mps2: it reaches the admission point at t_adm + (|y0| + lag) / v_c and
    # the entry's stop line L_e / v_c later; it arrives there at v_d (the tracker's tolerances)
    assert link.catch_up_accel_mps2 is not None
    lag = (v_c - float(link.v[0])) ** 2 / (2.0 * link.catch_up_accel_mps2)
    assert lag > 0.5 * float(dsg.wavelengths_m[e])  # not the crest nearest to its position
    t_slot = t_adm + (-y0 + lag) / v_c + l_e / v_c
    assert t_line == pytest.approx(t_slot, abs=0.1 + plant.dt_s)
    assert v_line == pytest.approx(dsg.speed_mps, abs=0.5)
    assert slots.misses == 0


@pytest.mark.parametrize("controller", ["kuramoto", "baseline"])
def test_the_kept_layout_and_rearmost_stay_those_of_the_links_as_they_are(
    controller: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The update keeps the links' stacked layout between steps and updates the segments'
    rearmost vehicles itself after an admission: after every update the kept layout is the
    one rebuilt from the links, and the rearmost that an insertion sees is the plant's."""
    checked = {"layouts": 0, "inserts": 0, "admitted": 0}
    update, insert, admit = EntryLinks.update, EntryLinks._insert, EntryLinks._admit_head

    def checked_update(self: EntryLinks, plant: GridPlant) -> None:
        update(self, plant)
        kept = self._lay
        assert kept is not None  # the update's check leaves it built
        self._lay = None
        fresh = self._layout()
        assert kept.sizes == fresh.sizes
        for a, b in zip(kept[:1] + kept[2:], fresh[:1] + fresh[2:], strict=True):
            np.testing.assert_array_equal(a, b)
        checked["layouts"] += 1

    def checked_insert(
        self: EntryLinks, plant: GridPlant, rear: np.ndarray, e: int, t: float
    ) -> bool:
        assert int(rear[e]) == int(plant.rearmost()[e])
        checked["inserts"] += 1
        return insert(self, plant, rear, e, t)

    def counted_admit(self: EntryLinks, plant: GridPlant, e: int, t: float, gated: bool) -> int:
        v = admit(self, plant, e, t, gated)
        checked["admitted"] += v >= 0
        return v

    monkeypatch.setattr(EntryLinks, "update", checked_update)
    monkeypatch.setattr(EntryLinks, "_insert", checked_insert)
    monkeypatch.setattr(EntryLinks, "_admit_head", counted_admit)
    run(short(), controller, record=False, plan_cache_dir=str(tmp_path))
    assert checked["layouts"] > 1000 and checked["inserts"] > 40 and checked["admitted"] >= 40
