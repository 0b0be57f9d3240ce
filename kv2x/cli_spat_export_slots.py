"""``kv2x spat-export --controller kuramoto-slots``: the SPaT that follows the slot grants.

Under ``kuramoto-slots`` the lights depend on the traffic (a movement is green only around the
box instants granted to it, :mod:`infrastructure.spat.grant_windows`), so there is no static
program to export: this runs the scenario in-process (``kv2x simulate --controller
kuramoto-slots``, the same run), and at ``--rate-hz`` builds the grant-derived SPaT of every
intersection from the scheduler's grants at that instant
(:class:`~infrastructure.spat.grant_build.GrantSpatBroadcaster`: each message checked for
conflicting greens, published payloads decoded again and audited). It writes

* ``timetable_<intersection>.csv``: the states the lights showed, ``t_start_s, t_end_s,
  signal_group, state`` (simulation seconds; the columns of the static export);
* ``spat_grants.json``: the broadcaster's counts and audit, the check that every automated
  vehicle crossed its stop line inside a green or amber of its own signal group
  (``stop_line_crossings``, with the least margin to a window edge), the display's
  consistency (``display``: a state that ended before its announced minEndTime, or a change
  out of the green-amber-red order), the scheduler's counters and the run's safety counts.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from kv2x.cli_common import out_dir_or_none

#: The order a signal group's states follow (flashing red of the failsafe aside).
_NEXT = {"protected-Movement-Allowed": "protected-clearance",
         "protected-clearance": "stop-And-Remain", "stop-And-Remain": "protected-Movement-Allowed"}


class GrantSpatTap:
    """The SPaT of a ``kuramoto-slots`` run, fed from the episode callback (:meth:`wrap`)."""

    def __init__(self, scenario: Any, dsg: Any, dsg_half: Any, rate_hz: float,
                 horizon_s: float) -> None:
        from infrastructure.spat.grant_build import GrantSpatBroadcaster
        from infrastructure.spat.plan import SpatNodeConfig, signal_specs
        from infrastructure.spat.slot_grants import grant_timing, segment_groups

        self.net = dsg_half.network
        self.specs = signal_specs(dsg)
        self.timing = grant_timing(dsg_half, scenario, SpatNodeConfig(), horizon_s=horizon_s)
        self.broadcaster = GrantSpatBroadcaster(self.specs, self.timing)
        self.every = max(1, round(1.0 / (rate_hz * scenario.sim.dt_s)))
        self.groups = segment_groups(self.net)
        self.rows: dict[str, dict[int, list[list[Any]]]] = {
            s.intersection_id: {g.signal_group_id: [] for g in s.signal_groups} for s in self.specs
        }
        self.crossings: dict[str, Any] = {"in_window": 0, "outside": 0, "worst_outside_s": 0.0,
                                          "first_outside": None, "min_margin_s": math.inf}
        self.display: dict[str, Any] = {"early_end": 0, "bad_transition": 0,
                                          "examples": []}
        self._prev: dict[tuple[str, int], tuple[str, float]] = {}
        self.clock: dict[str, Any] = {"max_jump_s": 0.0, "jumps_over_50ms": 0, "examples": []}
        self._clock: Any = None
        self._regrants = self._regrant_delta = 0

    def wrap(self, wave: Any, control: Any) -> Any:
        """The episode callback ``control`` followed by this tap's look at ``wave``."""

        def step(obs: Any, k: int) -> Any:
            cmd = control(obs, k)
            self.observe(wave, obs, k)
            return cmd

        return step

    def observe(self, wave: Any, obs: Any, k: int) -> None:
        from infrastructure.spat.slot_grants import box_clocks, held_instants

        crossing = obs.entered & (obs.move >= 0)
        if k % self.every and not crossing.any():
            return
        held = held_instants(wave, self.net)
        clocks = box_clocks(wave, self.net, obs.t_s)
        if crossing.any() and clocks:
            self._crossings(obs, crossing, held, clocks)
        if k % self.every == 0:
            self._clock_jitter(clocks)
            regrants = int(getattr(wave, "regrants", 0))
            self._regrant_delta, self._regrants = regrants - self._regrants, regrants
            self.broadcaster.tick(obs.t_s, held, clocks)
            self._record(obs.t_s)

    def _clock_jitter(self, clocks: Any) -> None:
        """How far the stop-line time of the next instant moved since the last tick [s] (the
        clock is the controller's observed mean phase, which moves as vehicles come and go)."""
        if not clocks:
            return
        c = next(iter(clocks.values()))
        if self._clock is not None:
            n = round(c.instant_at(c.t_ref_s)) + 1
            jump = abs(c.stop_line_time_s(n, 0) - self._clock.stop_line_time_s(n, 0))
            self.clock["max_jump_s"] = max(self.clock["max_jump_s"], jump)
            if jump > 0.05:
                self.clock["jumps_over_50ms"] += 1
                if len(self.clock["examples"]) < 10:
                    self.clock["examples"].append([round(c.t_ref_s, 2), round(jump, 4)])
        self._clock = c

    def _crossings(self, obs: Any, crossing: Any, held: Any, clocks: Any) -> None:
        """Each vehicle that crossed a stop line in the last step: inside a window of its own
        group (from the grants now held)?"""
        from infrastructure.spat.grant_windows import grant_windows

        spec_of = {s.intersection_id: s for s in self.specs}
        wins_of: dict[str, Any] = {}
        for j in crossing.nonzero()[0].tolist():
            mv = int(obs.move[j])
            seg_from = self.net.movements[mv].from_segment
            iid, gid = self.groups[seg_from]
            over_m = float(obs.s_m[j]) + float(self.net.length_m[int(obs.seg[j])]) + float(
                self.net.move_length_m[mv])
            t_c = float(obs.t_s) - over_m / max(float(obs.v_mps[j]), 0.1)
            if iid not in wins_of:
                wins_of[iid] = grant_windows(spec_of[iid], self.timing, held[iid], clocks[iid])
            gap = min((max(w.green_start_s - t_c, t_c - w.red_start_s, 0.0)
                       for w in wins_of[iid][gid]), default=math.inf)
            if gap <= 0.0:
                self.crossings["in_window"] += 1
                margin = max(min(t_c - w.green_start_s, w.red_start_s - t_c)
                             for w in wins_of[iid][gid])
                self.crossings["min_margin_s"] = min(self.crossings["min_margin_s"], margin)
                continue
            self.crossings["outside"] += 1
            self.crossings["worst_outside_s"] = max(self.crossings["worst_outside_s"], gap)
            if self.crossings["first_outside"] is None:
                self.crossings["first_outside"] = (
                    f"vehicle {int(obs.ids[j])} at {iid} group {gid}, t = {t_c:.2f} s, "
                    f"{gap:.3f} s outside its nearest window")

    def _record(self, t_s: float) -> None:
        sched = self.broadcaster.last_schedule
        for spec in self.specs:
            iid = spec.intersection_id
            for g in spec.signal_groups:
                gid = g.signal_group_id
                ev = sched.get(iid, {}).get(gid)
                state = "stop-Then-Proceed" if ev is None else ev[0].state.value
                rows = self.rows[iid][gid]
                if rows and rows[-1][2] == state:
                    rows[-1][1] = t_s
                else:
                    if rows:
                        rows[-1][1] = t_s
                    rows.append([t_s, t_s, state])
                self._consistency(iid, gid, t_s, state, None if ev is None else ev[0].end_min_s)

    def _consistency(self, iid: str, gid: int, t_s: float, state: str,
                     min_end: float | None) -> None:
        prev = self._prev.get((iid, gid))
        self._prev[(iid, gid)] = (state, math.inf if min_end is None else min_end)
        if prev is None or prev[0] == state:
            return
        what = None
        if "stop-Then-Proceed" in (prev[0], state):
            return  # into or out of the failsafe (no clock yet, or a refused message)
        if t_s < prev[1] - 1e-6:
            self.display["early_end"] += 1
            what = f"{prev[0]} ended at {t_s:.4f} s before its minEndTime {prev[1]:.4f} s"
        if _NEXT.get(prev[0], state) != state:
            self.display["bad_transition"] += 1
            what = f"{prev[0]} -> {state} at {t_s:.2f} s"
        if what is not None and len(self.display["examples"]) < 5:
            self.display["examples"].append(
                f"{iid} group {gid}: {what} (re-grants since the last tick: "
                f"{self._regrant_delta})")

    def write(self, out: Path) -> None:
        """The timetables (CSV per intersection)."""
        for iid, groups in self.rows.items():
            lines = ["t_start_s,t_end_s,signal_group,state"]
            rows = sorted((r[0], r[1], gid, r[2]) for gid, rs in groups.items() for r in rs)
            lines += [f"{a:.3f},{b:.3f},{gid},{st}" for a, b, gid, st in rows]
            (out / f"timetable_{iid}.csv").write_text("\n".join(lines) + "\n")

    def report(self) -> dict[str, Any]:
        """The JSON-ready report (``min_margin_s``: how far inside its window the closest
        crossing was [s]; null without crossings)."""
        crossings = dict(self.crossings)
        if not math.isfinite(crossings["min_margin_s"]):
            crossings["min_margin_s"] = None
        return {"broadcaster": self.broadcaster.report(), "stop_line_crossings": crossings,
                "display": self.display, "clock": self.clock, "rate_steps": self.every,
                "timing": self.timing.model_dump()}


def write_slots(args: argparse.Namespace, scenario: Any) -> int:
    """Run ``scenario`` under kuramoto-slots with the tap and write its outputs (module
    docstring); 0 when every message passed the audit and every crossing was inside its window,
    1 otherwise, 2 on bad input."""
    from agent.design.network_design import design
    from simulator_bridge.runs.kuramoto_episode import wave_slot_design
    from simulator_bridge.runs.simulate import run

    if args.format != "sumo":
        print("kv2x spat-export: --controller kuramoto-slots writes CSV timetables and a JSON "
              f"audit only; --format {args.format} is not supported with it", file=sys.stderr)
        return 2
    if not 0.1 <= args.rate_hz <= 100.0:
        print(f"kv2x spat-export: --rate-hz must be in [0.1, 100], got {args.rate_hz}",
              file=sys.stderr)
        return 2
    dem: dict[str, Any] = {}
    if args.seed is not None:
        dem["seed"] = args.seed
    if args.duration_s is not None:
        if not 1.0 <= args.duration_s <= 86_400.0:
            print(f"kv2x spat-export: --duration-s must be in [1, 86400], got {args.duration_s}",
                  file=sys.stderr)
            return 2
        dem["duration_s"] = args.duration_s
    if dem:
        scenario = scenario.model_copy(update={"demand": scenario.demand.model_copy(update=dem)})
    out = out_dir_or_none("spat-export", args.out)
    if out is None:
        return 2
    dsg = design(scenario)
    tap = GrantSpatTap(scenario, dsg, wave_slot_design(scenario, dsg), args.rate_hz,
                       args.horizon_s)
    res = run(scenario, "kuramoto-slots", record=False, wave_tap=tap.wrap)
    tap.write(out)
    report = {"controller": "kuramoto-slots", "scenario": scenario.name,
              "seed": scenario.demand.seed, "duration_s": scenario.demand.duration_s,
              "safety": {k: getattr(res.safety, k) for k in
                         ("collisions", "conflicts", "headway_violations")},
              "slot_reservation": res.extra.get("slot_reservation"),
              **tap.report()}
    (out / "spat_grants.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    b = report["broadcaster"]
    print(f"wrote {len(tap.rows)} grant-derived timetables and spat_grants.json to {out}/: "
          f"{b['audit']['messages']} messages, {b['audit']['conflicting_green_messages']} with "
          f"conflicting greens, {b['counts']['refused']} refused, {b['counts']['errors']} "
          f"errors; stop-line crossings {tap.crossings['in_window']} inside their green, "
          f"{tap.crossings['outside']} outside")
    ok = (b["audit"]["conflicting_green_messages"] == 0 and b["counts"]["refused"] == 0
          and b["counts"]["errors"] == 0 and tap.crossings["outside"] == 0)
    return 0 if ok else 1
