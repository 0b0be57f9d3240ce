"""Where ``kuramoto-slots``' entry delay and fuel go (issue 22), per calibration seed.

Run: ``.venv/bin/python bench/decompose_wave_slots.py --seeds 1000003 1000004 [--admit crest|wave]
[--zone-m Z] [--link-speed V] [--reach-speed R] [--reach-accel A] [--defer D] [--link-waves E]
[--link-cost C]``
(calibration seeds for tuning, development seeds 0-99 for checks, evaluation seeds refused;
``--reach-*`` the reach admission, ``--reach-speed 0`` the lead rule;
``--link-cost`` the least-cost search's price of a link wait,
``--admit`` the scheduler's
:data:`~agent.safety.wave_slot_reservation.ADMIT_RULE`, ``--zone-m`` the entry links'
admission zone, ``--link-speed`` their speed, all default the shipped ones). For the counted
vehicles it splits the summary's ``entry_delay_s_mean`` (time lost before the first box,
:func:`simulator_bridge.runs.result.entry_summary`, recomputed here from the same arrays and
printed beside it) into

* ``spill``: waiting before the link's upstream end (spill-back point queue),
* ``link``: time on the entry link beyond driving it at the link speed (braking for the
  admission point, queueing behind a held head),
* ``speed``: the entry segment (and the part of the link after admission) driven at the design
  speed ``v_d`` instead of the delay reference speed (the limit),
* ``shift``: the granted entry shift (crests after the first one the scheduler looked at) times
  the crest period,
* ``fallback``: the rest of the time to the granted crossing as planned at admission (falling
  back onto the crest behind the vehicle, catching up a crest after a slow admission),
* ``late``: crossing the entry stop line after the planned instant (re-grants).

and the energy-neutral fuel (the summary's ``fuel_g_mean``) into the link's fuel beyond its
cruise (``fuel_link_excess``), the fuel of cruising the route at ``v_d``
(``fuel_cruise_vd_route``), the network fuel beyond cruise at each step's own speed on
steps with a positive acceleration (``fuel_net_accel_excess``) and the others
(``fuel_net_other_excess``), and the kinetic-energy boundary term (``fuel_ke_term``). Nothing
here changes the measurement: it reads the run's own arrays (the default body and fuel
model, those of every run).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

import agent.safety.wave_clock as wsr
import agent.safety.wave_slot_reservation as wsrv
import simulator_bridge.runs.simulate as simulate
from agent.coordination.phase import TWO_PI
from agent.safety.wave_slot_reservation import WaveSlotReservation
from agent.scenario.model import PRESETS
from agent.scenario.seed_sets import CALIBRATION
from simulator_bridge.evaluation.episode import Command, Control
from simulator_bridge.plant.fuel import step_fuel_and_losses
from simulator_bridge.plant.protocol import Observation
from simulator_bridge.runs.summary import summarize


def decompose(scenario: Any, controller: str = "kuramoto-slots") -> dict[str, float]:
    """One run's decomposition (module docstring); means over the counted vehicles."""
    shift_of: dict[int, int] = {}
    plan_of: dict[int, float] = {}
    acc_fuel: dict[str, np.ndarray] = {}
    entry_v: dict[int, float] = {}
    box: list[WaveSlotReservation] = []

    def tap(wave: WaveSlotReservation, control: Control) -> Control:
        box.append(wave)
        for key, val in OVERRIDE.items():
            setattr(wave, key, val)
        admit = wave.admit

        def admit_rec(vid: int, route: Any, moves: Any, t: float) -> bool:
            k = (wave.entry_slot(int(route[0]), t) if wave.admit_rule == "crest" or
                 wave.psi_at(t) is None else wave.wave_slots(route, moves, t)[0])
            ok = admit(vid, route, moves, t)
            if ok:
                k0 = wave.grants[int(vid)][0][1]
                if k is not None:
                    shift_of[int(vid)] = k0 - k
                psi = wave.psi_at(t)
                phi = float(wave.offsets_rad[int(route[0])])
                if psi is not None:
                    plan_of[int(vid)] = t + (phi + TWO_PI * k0 - psi) / wave.omega_rad_s
            return ok

        wave.admit = admit_rec  # type: ignore[method-assign,assignment]

        def wrapped(obs: Observation, step: int) -> Command:
            cmd = control(obs, step)
            if obs.ids.size:
                for key in ("pos", "neg", "all"):
                    if key not in acc_fuel:
                        acc_fuel[key] = np.zeros(200_000)
                dt = scenario.sim.dt_s
                f = step_fuel_and_losses(obs.v_mps, obs.a_mps2, dt, res_body[0],
                                         res_model[0]).fuel_g
                cr = step_fuel_and_losses(obs.v_mps, np.zeros_like(obs.v_mps), dt, res_body[0],
                                          res_model[0]).fuel_g
                pos = obs.a_mps2 > 1e-3
                np.add.at(acc_fuel["all"], obs.ids, f)
                np.add.at(acc_fuel["pos"], obs.ids[pos], (f - cr)[pos])
                np.add.at(acc_fuel["neg"], obs.ids[~pos], (f - cr)[~pos])
                for j in np.flatnonzero(obs.entered & (obs.move < 0)).tolist():
                    entry_v.setdefault(int(obs.ids[j]), float(obs.v_mps[j]))
            return cmd

        return wrapped

    from simulator_bridge.plant.fuel import SMALL_CAR_1L2_GASOLINE_LINE, SMALL_HATCHBACK_1L2

    res_body, res_model = [SMALL_HATCHBACK_1L2], [SMALL_CAR_1L2_GASOLINE_LINE]
    res = simulate.run(scenario, controller, record=False,
                       wave_tap=tap if controller == "kuramoto-slots" else None)
    s: dict[str, Any] = summarize(res)
    c = res.counted & np.isfinite(res.exit_s)
    net = res.design.network  # type: ignore[union-attr]
    le = net.length_m[res.demand.routes[:, 0]]
    v_ref = res.delay_reference_speed_mps
    y = np.asarray(res.extra["entry_link_admit_pos_m"], dtype=float)
    t_line = res.admit_s + res.hop_time_s[:, 0]  # type: ignore[index]
    lost = t_line - res.arrival_s - le / v_ref - res.entry_free_s
    t_in = TL["t_link_in"]
    v_in = TL["v_in"]
    length = TL["length"]
    spill = t_in - res.arrival_s
    link_loss = (res.admit_s - t_in) - (length + y) / v_in
    if box:
        wave = box[0]
        v_d = wave.design_speed_mps(int(res.demand.routes[0, 0]))
        period = TWO_PI / wave.omega_rad_s
    else:
        v_d, period = float(res.design.speed_mps), 0.0  # type: ignore[union-attr]
    seg_d = le - y  # entry segment plus the link after admission [m]
    speed = seg_d / v_d - seg_d / v_ref
    shift = np.array([shift_of.get(i, 0) for i in range(res.demand.n)], dtype=float) * period
    rest = (t_line - res.admit_s) - seg_d / v_d - shift
    # the granted crossing instant as planned at admission: the part of the entry segment's
    # time beyond v_d and the shift (falling back onto the granted crest), and the lateness
    plan = np.array([plan_of.get(i, np.nan) for i in range(res.demand.n)])
    late = t_line - plan
    fallback = (plan - res.admit_s) - seg_d / v_d - shift
    out = {k: float(np.nanmean(v[c])) for k, v in (
        ("lost", lost), ("spill", spill), ("link", link_loss), ("speed", speed),
        ("shift", shift), ("rest", rest), ("fallback", fallback), ("late", late))}
    out["late_over_1s_share"] = float(np.nanmean(late[c] > 1.0))
    out["regrants"] = float(box[0].regrants) if box else 0.0
    out["entry_delay_s_mean"] = float(s["entry_delay_s_mean"])
    out["shifted_share"] = float(np.mean(shift[c] > 0))
    out["v_admit_mean"] = float(np.nanmean(
        [entry_v.get(int(i), np.nan) for i in np.flatnonzero(c)]))
    out.update(_fuel_parts(res, s, c, v_d, acc_fuel))
    return out


def _fuel_parts(res: Any, s: dict[str, Any], c: np.ndarray, v_d: float,
                acc_fuel: dict[str, np.ndarray]) -> dict[str, float]:
    """The fuel parts of the module docstring, the safety counts and the run's means."""
    o = res.outcomes()
    cruise_gpm = step_fuel_and_losses(np.full(1, v_d), np.zeros(1), 1.0, res.body,
                                      res.fuel_model).fuel_g[0] / v_d
    link_fuel = np.asarray(res.extra["entry_link_fuel_g"], dtype=float)
    net_fuel = res.fuel_g - link_fuel
    n = res.demand.n
    return {
        "fuel_neutral": float(o.fuel_g[c].mean()), "fuel_summary": float(s["fuel_g_mean"]),
        "fuel_raw": float(res.fuel_g[c].mean()), "fuel_link_excess": float(link_fuel[c].mean()),
        "fuel_network": float(net_fuel[c].mean()),
        "fuel_cruise_vd_route": float((cruise_gpm * res.route_length_m)[c].mean()),
        "fuel_net_tap": float(acc_fuel["all"][:n][c].mean()) if acc_fuel else float("nan"),
        "fuel_net_accel_excess": float(acc_fuel["pos"][:n][c].mean()) if acc_fuel else 0.0,
        "fuel_net_other_excess": float(acc_fuel["neg"][:n][c].mean()) if acc_fuel else 0.0,
        "fuel_ke_term": float((o.fuel_g - o.fuel_g_raw)[c].mean()),
        "v_exit_mean": float(np.nanmean(o.exit_speed_mps[c])),
        "v_boundary_in": float(np.nanmean(o.entry_speed_mps[c])),
        "delay_s_per_km": float(s["delay_s_per_km_mean"]), "pet_min": float(s["pet_s_min"]),
        "unsafe": float(int(s["collisions"]) + int(s["conflicts"])
                        + int(s["headway_violations"])),
        "unfinished": float(s["counted_unfinished"]),
        "route_m": float(res.route_length_m[c].mean()),
    }


#: scheduler attributes set on every run's scheduler (``--link-waves``, ``--defer``)
OVERRIDE: dict[str, int | float | bool | None] = {}
#: the link's per-vehicle times of the last run (set by the patched result hook)
TL: dict[str, Any] = {}


def _hook_link() -> None:
    orig = simulate._result

    def result(ctx: Any, controller: str, extra: dict[str, object], t0: float) -> Any:
        link = ctx.plant.entry_link
        TL.update(t_link_in=link.t_link_in.copy(), v_in=link.v_in, length=link.length_m)
        return orig(ctx, controller, extra, t0)

    simulate._result = result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", choices=sorted(PRESETS), default="paper-safe")
    p.add_argument("--seeds", type=int, nargs="+", default=[1000003, 1000004])
    p.add_argument("--controller", default="kuramoto-slots")
    p.add_argument("--margin", type=float, default=None,
                   help="the clock's speed margin (default: the scenario's, "
                   "agent.safety.wave_clock.scenario_speed_margin)")
    p.add_argument("--headroom", type=float, default=wsr.WAVE_SLOT_SPEED_HEADROOM,
                   help="the clock's speed headroom below the limit (default: the shipped)")
    p.add_argument("--zone-m", type=float, default=None,
                   help="the entry links' admission zone [m] (default: the plant's)")
    p.add_argument("--link-speed", type=float, default=None,
                   help="the entry links' speed [m/s] (default: the plant's, the clock's)")
    p.add_argument("--rate", type=float, default=None,
                   help="demand per entry [veh/h] (default: the scenario's)")
    p.add_argument("--admit", choices=["crest", "wave"], default=wsrv.ADMIT_RULE)
    p.add_argument("--lead", type=int, default=wsrv.ADMIT_LEAD_CRESTS,
                   help="crests ahead of the crest at or ahead of the head (--admit wave; "
                   "-1: the crest behind it)")
    p.add_argument("--reach-speed", type=float, default=wsrv.ADMIT_REACH_SPEED_MPS,
                   help="cruise speed [m/s] of the reach admission (0: off, the --lead rule)")
    p.add_argument("--reach-accel", type=float, default=None,
                   help="its acceleration and braking [m/s^2] (default: the scenario's)")
    p.add_argument("--link-waves", type=int, default=None,
                   help="extra crests a vehicle may take on a link by slowing (default: the "
                   "scenario's, agent.safety.wave_slot_reservation.scenario_link_waves)")
    p.add_argument("--link-cost", type=float, default=wsrv.LINK_WAVE_COST,
                   help="the least-cost search's price of a crest waited on a link, in entry "
                   "crests (default: the shipped rule; none: lexicographic)")
    p.add_argument("--hold-box", type=int, choices=[0, 1], default=None,
                   help="1: no braking in the box (agent.safety.wave_slot_box), 0: off "
                   "(default: the shipped rule, on with link waves)")
    p.add_argument("--hold-follow", type=int, choices=[0, 1], default=None,
                   help="1: the box hold lasts lane_sep half waves longer (until the follower "
                   "has left its box), 0: the box alone (default: the shipped rule)")
    p.add_argument("--defer", type=int, default=wsrv.MAX_DEFER_WAVES,
                   help="entry shifts tried before a vehicle waits outside")
    args = p.parse_args()
    bad = [s for s in args.seeds if s not in CALIBRATION and not 0 <= s <= 99]
    if bad:
        p.error(f"--seeds {bad}: not calibration (1000 and up) or development (0-99) seeds")
    if args.margin is not None:
        wsr.WAVE_SLOT_SPEED_MARGIN = wsr.GAP_DESIGN_SPEED_MARGIN = args.margin
    wsr.WAVE_SLOT_SPEED_HEADROOM = args.headroom
    wsrv.ADMIT_RULE, wsrv.ADMIT_LEAD_CRESTS = args.admit, args.lead
    wsrv.ADMIT_REACH_SPEED_MPS = args.reach_speed or None
    if args.reach_accel is not None:
        wsrv.ADMIT_REACH_ACCEL_MPS2 = wsrv.GAP_DESIGN_REACH_ACCEL_MPS2 = args.reach_accel
    if args.link_waves is not None:
        OVERRIDE["max_link_waves"] = args.link_waves
    OVERRIDE.update(max_defer_waves=args.defer,
                    link_wave_cost=args.link_cost,
                    hold_box=None if args.hold_box is None else bool(args.hold_box))
    if args.hold_follow is not None:
        OVERRIDE["hold_for_follower"] = bool(args.hold_follow)
    _hook_link()
    if args.zone_m is not None or args.link_speed is not None:
        import simulator_bridge.plant.entry_link as el

        init = el.EntryLinks.__init__

        def init_zone(self: Any, *a: Any, **kw: Any) -> None:
            if args.zone_m is not None:
                kw["gate_zone_m"] = {e: args.zone_m for e in kw["gate_zone_m"]}
            if args.link_speed is not None:
                kw["entry_speed_mps"] = args.link_speed
            init(self, *a, **kw)

        el.EntryLinks.__init__ = init_zone  # type: ignore[method-assign]
    base = PRESETS[args.scenario]
    rows = []
    for seed in args.seeds:
        upd: dict[str, Any] = {"seed": seed}
        if args.rate is not None:
            upd["rate_veh_h"] = args.rate
        sc = base.model_copy(update={"demand": base.demand.model_copy(update=upd)})
        r = decompose(sc, args.controller)
        rows.append(r)
        print(seed, " ".join(f"{k}={v:.3f}" for k, v in r.items()), flush=True)
    keys = rows[0].keys()
    print("mean", " ".join(f"{k}={np.mean([r[k] for r in rows]):.3f}" for k in keys))


if __name__ == "__main__":
    main()
