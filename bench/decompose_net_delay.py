"""Where the method's delay goes on a SUMO network (``kv2x sumo run --net``, issues 22 and 23).

Run: ``.venv/bin/python bench/decompose_net_delay.py --net simulator_bridge/nets/rand-seed11.net.xml
--rate-veh-h 600 [--duration 300] [--seed 3] [--scenario paper-safe] [--fallback-slots]
[--out DIR] [--json FILE]``

It runs the same design and the same :func:`simulator_bridge.sumo.net_run.run_net` as
``kv2x sumo run --net NET --controller kuramoto`` and watches the controller's steps without
changing them. Each counted vehicle's delay (the summary's: exit, or the completion of an
unfinished one at the free speed, less arrival less the route at the delay reference speed
``v_free``, the road's limit; :meth:`RunResult.outcomes`) splits into

* ``entry_*``: arrival to insertion into SUMO: every step it waits in the admission's point
  queue goes to the reason the vehicle at the head of its entry was refused this step
  (``entry_flow``: a segment of its route had no token, the design's capacity;
  ``entry_room``: a segment was congested; ``entry_order``: the entry was closed, the one
  admitted before has not entered SUMO yet, or admitted one this step), and
  ``entry_insert``: admitted, until SUMO inserts it;
* for every step of the vehicle in the network, its lost time ``dt (1 - v / v_free)`` =
  ``dt (1 - v_p / v_free)`` (``cruise_vd``: the segment's design speed ``v_p`` below the
  limit) + ``dt (v_p - v) / v_free`` (the deficit below the design speed), the deficit to
  the first that applies of
  - ``hold_{fallback,offslot}_{room,foe,approach}``: the vehicle stands or is braked
    (the car-following rule changed its jerk, or it creeps up on its hold), and its hold
    position before a fallback movement (the yield rule's), or before a phased movement it
    lost its slot for, is nearer than its leader's obstacle: a candidate refused for room on
    the exit (:meth:`FallbackYield.room`), refused for a foe's passage, or not a candidate
    yet (closing up on its stop line; or granted a fallback slot, waiting for it);
  - ``queue_{fallback,offslot}``: it stands or is braked for its leader, and the queue's
    head (following leaders) is held as above;
  - ``car_following``: it stands or is braked for a leader that is not held;
  - ``crossing``: released, crossing the box by the yield rule's profile (accelerating from
    its hold);
  - ``tracking_accel``: the rest while it accelerates (back to ``v_p`` after a stop, a
    crossing or a slower segment, by the tracker's profile);
  - ``tracking``: the rest, the tracker's own profile (slowing for a later wave, catching up;
    negative while faster than ``v_p``);
* ``completion``: an unfinished vehicle's rest of the route completed at the free speed
  beyond the remaining length at ``v_free`` (its acceleration from its speed at the end);
* ``unaccounted``: delay less the terms (steps before the first observation, the route
  length against the distance SUMO drove, rounding), so the sum is exact.

Every term is given in s (mean over the counted vehicles) and in s/km (the mean of the
vehicles' term over their own route length, as the summary's ``delay_s_per_km_mean``, which
the terms' sum equals).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

TERMS = ("entry_flow", "entry_room", "entry_order", "entry_insert",
         "hold_fallback_room", "hold_fallback_foe", "hold_fallback_approach",
         "hold_offslot_room", "hold_offslot_foe", "hold_offslot_approach",
         "queue_fallback", "queue_offslot", "car_following", "crossing", "cruise_vd",
         "tracking_accel", "tracking", "completion", "unaccounted")


class _Watch:
    """Per vehicle, its lost time per term (module docstring), filled by the wrapped steps."""

    def __init__(self, n: int) -> None:
        self.loss: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(n))
        self.queue_steps: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(n))
        self.room_refused: set[int] = set()
        self.hold: np.ndarray = np.zeros(0)
        self.cross: np.ndarray = np.zeros(0, dtype=bool)
        self.braked: np.ndarray = np.zeros(0, dtype=bool)
        self.t_go: np.ndarray = np.zeros(0)
        self.cands: set[int] = set()
        self.released: set[int] = set()
        self.admission: Any = None  # the controller's entry admission (instrumented report)


def _instrument_admission(adm: Any) -> None:
    """Replace ``adm``'s report by one that records, per step, the vehicle refused and why
    (``reasons``: vehicle -> ``refused_flow``/``refused_room``; reset by the caller)."""
    from infrastructure.roads.admission import AdmissionReport

    class _Since(dict[int, float]):
        last = -1

        def setdefault(self, key: Any, default: Any = None) -> Any:
            self.last = key
            return super().setdefault(key, default)

    class _Report(AdmissionReport):
        reasons: dict[int, str]

        def __setattr__(self, name: str, value: Any) -> None:
            if name in ("refused_flow", "refused_room") and name in self.__dict__ \
                    and value > self.__dict__[name]:
                last = getattr(self.held_since_s, "last", -1)
                self.__dict__.setdefault("reasons", {})[last] = name
            object.__setattr__(self, name, value)

    old = adm.report
    rep = _Report(held_since_s=_Since(old.held_since_s), wait_s=old.wait_s,
                  refused_flow=old.refused_flow, refused_room=old.refused_room,
                  queue_max=old.queue_max)
    rep.__dict__["reasons"] = {}
    adm.report = rep


def _install(watch: _Watch, v_free: float) -> list[tuple[Any, str, Any]]:
    """Wrap the controller's steps (restored by the caller from the returned originals)."""
    import infrastructure.roads.admission as ad
    import infrastructure.roads.yield_rule as yr
    import simulator_bridge.sumo.net_kuramoto as nk

    saved: list[tuple[Any, str, Any]] = [
             (nk.NetKuramotoControl, "__call__", nk.NetKuramotoControl.__call__),
             (nk.NetKuramotoControl, "_yield_at_boxes", nk.NetKuramotoControl._yield_at_boxes),
             (nk, "car_following", nk.car_following),
             (yr.FallbackYield, "room", yr.FallbackYield.room),
             (yr.FallbackYield, "step", yr.FallbackYield.step),
             (ad.EntryAdmission, "step", ad.EntryAdmission.step)]
    call, yab, cf, room, gstep, astep = (saved[i][2] for i in range(6))

    def room_w(self: Any, c: Any) -> bool:
        ok = bool(room(self, c))
        if not ok:
            watch.room_refused.add(int(c.vehicle_id))
        return ok

    def step_w(self: Any, t_s: float, candidates: list[Any], others: list[Any]) -> set[int]:
        got: set[int] = gstep(self, t_s, candidates, others)
        watch.cands.update(int(c.vehicle_id) for c in candidates)
        watch.released |= got
        return got

    def yab_w(self: Any, obs: Any, mine: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hold, cross = yab(self, obs, mine)
        watch.hold, watch.cross = hold.copy(), cross.copy()
        return hold, cross

    def cf_w(*a: Any, **k: Any) -> tuple[np.ndarray, np.ndarray]:
        jerk, braked = cf(*a, **k)
        watch.braked = braked
        return jerk, braked

    def astep_w(self: Any, t_s: float, occupancy: Any, waiting: Any,
                closed_entries: set[int] | None = None) -> set[int]:
        if watch.admission is not self:
            _instrument_admission(self)
            watch.admission = self
        self.report.reasons.clear()
        got: set[int] = astep(self, t_s, occupancy, waiting, closed_entries)
        reasons = self.report.reasons
        head: dict[int, str] = {}  # entry -> why the ones waiting there wait this step
        for vid, entry, _ in waiting:
            if vid in got:
                head.setdefault(entry, "entry_order")  # one per entry and step
                continue
            why = head.setdefault(entry, {"refused_flow": "entry_flow",
                                          "refused_room": "entry_room"}.get(
                                              reasons.get(vid, ""), "entry_order"))
            if vid < watch.queue_steps["entry_flow"].size:
                watch.queue_steps[why][vid] += 1.0
        return got

    def call_w(self: Any, obs: Any, step: int) -> Any:
        watch.room_refused, watch.cands, watch.released = set(), set(), set()
        n = obs.ids.size
        watch.hold, watch.cross = np.full(n, math.inf), np.zeros(n, dtype=bool)
        watch.braked = np.zeros(n, dtype=bool)
        watch.t_go = np.zeros(n)
        kstep = self.kur.step

        def kstep_w(*a: Any, **k: Any) -> Any:
            out = kstep(*a, **k)
            watch.t_go = np.asarray(out.time_to_go_s, dtype=np.float64).copy()
            return out

        self.kur.step = kstep_w
        try:
            out = call(self, obs, step)
        finally:
            del self.kur.step  # the instance attribute: the class's method again
        if n:
            _account(self, watch, obs, v_free)
        return out

    nk.NetKuramotoControl.__call__ = call_w  # type: ignore[method-assign]
    nk.NetKuramotoControl._yield_at_boxes = yab_w  # type: ignore[method-assign]
    nk.car_following = cf_w
    yr.FallbackYield.room = room_w  # type: ignore[method-assign]
    yr.FallbackYield.step = step_w  # type: ignore[method-assign]
    ad.EntryAdmission.step = astep_w  # type: ignore[method-assign]
    return saved


def _account(ctl: Any, watch: _Watch, obs: Any, v_free: float) -> None:
    """One step's lost time of every row, to its term (module docstring)."""
    from agent.safety.safe_following import stop_distance_m
    from simulator_bridge.evaluation.metrics import STOP_SPEED_MPS

    dt, sup = ctl.dt, ctl.sup
    v = np.asarray(obs.v_mps, dtype=np.float64)
    v_p = np.asarray(ctl.d.speeds_mps, dtype=np.float64)[obs.seg]
    cruise = dt * (1.0 - v_p / v_free)
    deficit = dt * (v_p - v) / v_free
    n = v.size
    hold = watch.hold
    leader = np.asarray(obs.leader)
    lead_obst = np.full(n, math.inf)
    has = leader >= 0
    if has.any():
        lr = leader[has]
        d_l = stop_distance_m(v[lr], np.asarray(obs.a_mps2)[lr], sup.emergency_decel_mps2,
                              sup.emergency_jerk_mps3)
        lead_obst[has] = np.asarray(obs.leader_s_m)[has] + d_l \
            - (sup.headway_m + sup.headway_margin_m)
    held = np.isfinite(hold)
    creep = held & ~watch.cross & (watch.t_go <= 0.0)
    constrained = watch.braked | (v < STOP_SPEED_MPS) | creep
    fb_moves = ctl.fallback
    cause: list[str | None] = [None] * n  # the own hold's term of a held-and-bound row
    for k in range(n):
        if constrained[k] and held[k] and hold[k] <= lead_obst[k]:
            vid = int(obs.ids[k])
            kind = "fallback" if ctl._next_move(obs, k) in fb_moves else "offslot"
            if vid in watch.cands and vid not in watch.released:
                why = "room" if vid in watch.room_refused else "foe"
            else:
                why = "approach"
            cause[k] = f"hold_{kind}_{why}"

    def queue_term(k: int) -> str:
        """The term of a row bound by its leader: the queue's head's hold, or car-following."""
        seen = 0
        j = int(leader[k])
        while j >= 0 and seen < n:
            if cause[j] is not None:
                return "queue_" + str(cause[j]).split("_")[1]
            if not constrained[j]:
                return "car_following"
            j = int(leader[j])
            seen += 1
        return "car_following"

    loss = watch.loss
    for k, vid in enumerate(obs.ids.tolist()):
        loss["cruise_vd"][vid] += cruise[k]
        if cause[k] is not None:
            term = str(cause[k])
        elif constrained[k] and (has[k] or not held[k]):
            term = queue_term(k) if has[k] else "tracking"
        elif watch.cross[k]:
            term = "crossing"
        elif obs.a_mps2[k] > 0.05:
            term = "tracking_accel"
        else:
            term = "tracking"
        loss[term][vid] += deficit[k]


def decompose(net: str, rate: float, duration: float, seed: int, scenario_name: str,
              fallback_slots: bool, out_dir: Path) -> dict[str, Any]:
    """One run's decomposition (module docstring): per-vehicle means [s] and [s/km]."""
    from agent.scenario.model import load_scenario
    from kv2x.cli_design_net import net_design
    from simulator_bridge.sumo.net_plant import net_demand
    from simulator_bridge.sumo.net_run import run_net

    sc = load_scenario(scenario_name)
    sc = sc.model_copy(update={"demand": sc.demand.model_copy(update={
        "rate_veh_h": float(rate), "duration_s": float(duration), "seed": seed})})
    d = net_design(sc, net, "single")
    v_free = sc.speed_limit_mps
    n = net_demand(d, rate, duration, sc.demand.right_turn_share, seed).n
    watch = _Watch(n)
    saved = _install(watch, v_free)
    try:
        res, summary = run_net(d, sc, Path(net), controller="kuramoto", rate_veh_h=rate,
                               out_dir=out_dir, fallback_slots=fallback_slots)
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)
    assert res.demand.n == n
    assert abs(res.delay_reference_speed_mps - v_free) < 1e-9
    ov = res.outcomes()
    counted = ov.counted
    km = np.asarray(res.route_length_m, dtype=np.float64) / 1000.0
    delay_s = ov.delay_s_per_km * km
    terms = {t: np.zeros(n) for t in TERMS}
    for t, arr in watch.loss.items():
        terms[t] = arr.copy()
    # the entry: arrival to SUMO's insertion (the run's admit_s), the admission's point queue
    # up to the step it admitted the vehicle (split as the steps it waited there), then SUMO
    t_end = res.t_end_s
    admit = np.where(np.isfinite(res.admit_s), res.admit_s, t_end)
    entry = np.clip(admit - res.arrival_s, 0.0, None)
    rep = watch.admission.report if watch.admission is not None else None
    t_adm = np.full(n, math.nan)
    if rep is not None:
        for vid, w in rep.wait_s.items():
            t_adm[vid] = rep.held_since_s[vid] + w
    queued = np.where(np.isfinite(t_adm), np.clip(t_adm - res.arrival_s, 0.0, None),
                      np.where(np.isfinite(res.admit_s), 0.0, entry))
    queued = np.minimum(queued, entry)
    steps = sum(watch.queue_steps[t] for t in ("entry_flow", "entry_room", "entry_order"))
    for t in ("entry_flow", "entry_room", "entry_order"):
        share = np.divide(watch.queue_steps[t], steps, out=np.zeros(n), where=steps > 0)
        terms[t] = queued * share
    # a vehicle queued less than one step (none counted): its queue time is the order's
    terms["entry_order"] += np.where(steps > 0, 0.0, queued)
    terms["entry_insert"] = entry - queued
    # an unfinished vehicle: its completion beyond the remaining route at v_free
    unf = ov.unfinished
    if unf.any() and res.end_remaining_m is not None:
        done_s = np.maximum(t_end, res.arrival_s)
        terms["completion"] = np.where(
            unf, ov.travel_time_s - (done_s - res.arrival_s)
            - np.asarray(res.end_remaining_m) / v_free, 0.0)
        terms["completion"] = np.where(np.isfinite(res.admit_s) | ~unf,
                                       terms["completion"],
                                       ov.travel_time_s - (t_end - res.arrival_s)
                                       - res.route_length_m / v_free)
    terms["unaccounted"] = delay_s - sum(terms[t] for t in TERMS if t != "unaccounted")
    per_km = {t: terms[t] / km for t in TERMS}
    check = float(sum(per_km[t][counted].mean() for t in TERMS))
    ref = summary["delay_s_per_km_mean"]
    assert isinstance(ref, float)
    assert abs(check - ref) < 1e-3, (check, ref)
    fb = summary.get("fallback")
    return {
        "net": net, "rate_veh_h": rate, "seed": seed, "fallback_slots": fallback_slots,
        "finished": int((counted & ~unf).sum()), "counted": int(counted.sum()),
        "delay_s_per_km_mean": summary["delay_s_per_km_mean"],
        "terms_sum_s_per_km": round(check, 4),
        "delay_s_mean": round(float(delay_s[counted].mean()), 2),
        "route_km_mean": round(float(km[counted].mean()), 4),
        "design_speed_mps": float(d.params.speed_mps), "v_free_mps": v_free,
        "segment_speeds_mps": sorted({round(float(x), 2) for x in d.speeds_mps}),
        "collisions": summary.get("collisions"), "conflicts": summary.get("conflicts"),
        "headway_violations": summary.get("headway_violations"),
        "pet_s_min": summary.get("pet_s_min"), "teleports": summary.get("teleports"),
        "admission": summary.get("admission"),
        "fallback": {k: fb.get(k) for k in ("vehicles_routed", "movements")}
        if isinstance(fb, dict) else None,
        "terms_s": {t: round(float(terms[t][counted].mean()), 2) for t in TERMS},
        "terms_s_per_km": {t: round(float(per_km[t][counted].mean()), 2) for t in TERMS},
    }


def main(argv: list[str] | None = None) -> int:
    """Run one cell and print its decomposition."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--net", required=True)
    ap.add_argument("--rate-veh-h", type=float, required=True)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--scenario", default="paper-safe")
    ap.add_argument("--fallback-slots", action="store_true")
    ap.add_argument("--out", default=None, help="SUMO output directory (default: a temp one)")
    ap.add_argument("--json", default=None, help="also write the result here")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        got = decompose(a.net, a.rate_veh_h, a.duration, a.seed, a.scenario, a.fallback_slots,
                        Path(a.out or tmp))
    print(f"{got['net']} {got['rate_veh_h']:g} veh/h seed {got['seed']} fallback slots "
          f"{got['fallback_slots']}: delay {got['delay_s_per_km_mean']} s/km (terms sum "
          f"{got['terms_sum_s_per_km']}; {got['delay_s_mean']} s over {got['route_km_mean']} km "
          f"mean), {got['finished']}/{got['counted']} finished, collisions {got['collisions']} "
          f"conflicts {got['conflicts']} headway {got['headway_violations']} PET min "
          f"{got['pet_s_min']} teleports {got['teleports']}; v_p {got['segment_speeds_mps']} "
          f"v_free {got['v_free_mps']}; fallback {got['fallback']}")
    print(f"  admission {got['admission']}")
    for t in TERMS:
        print(f"  {t:<24} {got['terms_s'][t]:8.2f} s  {got['terms_s_per_km'][t]:8.2f} s/km")
    if a.json:
        Path(a.json).write_text(json.dumps(got, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
