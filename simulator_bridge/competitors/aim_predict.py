"""What an AIM driver agent expects of the vehicles around it, and the checks of its plan
against them (pure numpy, no I/O).

A vehicle's predicted motion (:meth:`Forecast.motion`): its granted plan while it lasts, then
the law of a vehicle without a plan (:func:`simulator_bridge.competitors.aim_plans.free_rollout`)
towards its *stop point*: the next stop line it holds no reservation of (less the hold margin),
or its own leader's emergency stop point less the headway, whichever comes first (it brakes
with the emergency profile where the law would pass it: the supervisor's hold at the line and
its car-following rule make it so in the plant). A vehicle on
the link past a box that has not got the next box yet therefore brakes for the line, or for the
queue ahead of it, in the forecast as in the plant: the case the old constant-speed forecast
missed (a reserved vehicle that assumed its leader kept going braked through the box behind it).

A plan is accepted (:meth:`Forecast.plan_ok`) when, at every step until its front has cleared
the box, it keeps the headway ``s <= s_l - S`` and the supervisor's rule, next state against the
leader's state now (the stopping invariant ``s' + D(v', a') <= s_l + D(v_l, a_l) - S`` and the
one-step position limit), to its lane leader's forecast (``D``: the emergency stop distance, so
the supervisor never cuts the plan while the leader drives as forecast) and to
every granted plan of another approach into the same exit, in both orders. With the forecast's
final stop point, the first condition is the exit-lane storage rule: the vehicle's own stop
point stays behind the leader's stop point less the headway, so it clears the box into free
space or is not granted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.arrays import BoolArray, FloatArray
from agent.design.network import Network
from agent.safety.safe_following import step_state, stop_distance_m
from simulator_bridge.competitors.aim_plans import AimDriverParams, Plan, free_rollout
from simulator_bridge.plant.protocol import Observation

Motion = tuple[FloatArray, FloatArray, FloatArray]


def invariant_ok(p: AimDriverParams, s_hw: float, f: Motion, lead: Motion) -> BoolArray:
    """Per step ``k``: the follower ``f`` keeps the headway ``s_hw`` [m] to ``lead`` (both in
    one frame) and its next state keeps the supervisor's rule against the leader's state now
    (as :meth:`agent.safety.supervisor.Supervisor.step` checks it: the stopping invariant
    ``s[k+1] + D(v[k+1], a[k+1]) <= s_l[k] + D(v_l[k], a_l[k]) - S`` and the position limit
    ``s[k+1] <= s_l`` after one step of emergency jerk from ``k``, less ``S``). Comparing
    equal times instead misses the one-step lag, ``(v + dD/dt) dt``, more than the plans'
    headway margin in a discharging platoon: the supervisor then cut the follower's
    granted plan after its commit point and the vehicle crossed late (PET under g)."""
    e_dec, e_jk = p.emergency_decel_mps2, p.emergency_jerk_mps3
    head = np.asarray(f[0] <= lead[0] - s_hw)
    if f[0].size < 2:
        return head
    lhs = f[0][1:] + stop_distance_m(f[1][1:], f[2][1:], e_dec, e_jk)
    s_l, v_l, a_l = lead[0][:-1], lead[1][:-1], lead[2][:-1]
    rhs = s_l + stop_distance_m(v_l, a_l, e_dec, e_jk) - s_hw
    least, _v, _a = step_state(s_l, v_l, a_l, np.full(s_l.size, -e_jk), p.dt_s)
    limit = np.maximum(least, s_l) - s_hw
    nxt = np.ones(f[0].size, dtype=bool)
    nxt[:-1] = (lhs <= rhs) & (f[0][1:] <= limit)
    return np.asarray(head & nxt)


@dataclass
class Forecast:
    """The forecasts of one step (module docstring); ``plans`` and ``committed`` are the
    controller's (vehicle -> plan, vehicle -> approach of a kept reservation)."""

    net: Network
    p: AimDriverParams
    obs: Observation
    step: int
    plans: dict[int, Plan]
    committed: dict[int, int]
    exit_seg: BoolArray  # per segment: an exit (no stop line at its end)

    def __post_init__(self) -> None:
        p, obs = self.p, self.obs
        self.row_of = {int(v): j for j, v in enumerate(obs.ids.tolist())}
        self.s_hw = p.headway_m + p.headway_margin_m
        self.lead_stop = np.full(obs.ids.size, np.inf)
        has = obs.leader >= 0
        if has.any():
            lr = obs.leader[has]
            d_l = stop_distance_m(obs.v_mps[lr], obs.a_mps2[lr], p.emergency_decel_mps2,
                                  p.emergency_jerk_mps3)
            self.lead_stop[has] = obs.leader_s_m[has] + d_l - self.s_hw

    def _line_past_box_m(self, move: int) -> float:
        """Stop point of the line after movement ``move``'s exit link in the frame of its
        approach (+inf past an exit)."""
        net = self.net
        to = net.movements[move].to_segment
        if self.exit_seg[to]:
            return np.inf
        return float(net.move_length_m[move] + net.length_m[to]) - self.p.hold_margin_m

    def _plan_states(self, row: int, n: int) -> tuple[Motion, float] | None:
        """The next ``n`` states of ``row``'s granted plan (fewer where it ends; its frame)
        and the offset into the vehicle's current frame; None without a plan."""
        net = self.net
        pl = self.plans.get(int(self.obs.ids[row]))
        if pl is None:
            return None
        seg = int(self.obs.seg[row])
        off = 0.0 if seg == pl.approach else -float(net.length_m[seg] + net.move_length_m[pl.move])
        k = min(self.step - pl.step0, pl.s.size - 1)
        ks = slice(k, min(k + n, pl.s.size))
        return (pl.s[ks], pl.v[ks], pl.a[ks]), off

    def hard_stop(self, row: int, n: int, depth: int = 2) -> FloatArray:
        """Per step of the next ``n``, the furthest point [m, ``row``'s current frame] its front
        may reach stopping: its leader's emergency stop point less the headway, the leader
        taken along its own forecast (``depth`` leaders deep), beyond that held where it is."""
        p, obs = self.p, self.obs
        lr = int(obs.leader[row])
        if lr < 0 or depth <= 0:
            return np.full(n, float(self.lead_stop[row]))
        (s_l, v_l, a_l), off = self.motion(lr, n, depth - 1)
        shift = float(obs.leader_s_m[row]) - float(obs.s_m[lr]) + off
        return np.asarray(s_l + shift + stop_distance_m(
            v_l, a_l, p.emergency_decel_mps2, p.emergency_jerk_mps3) - self.s_hw)

    def motion(self, row: int, n: int, depth: int = 2) -> tuple[Motion, float]:
        """The forecast ``(s, v, a)`` of vehicle ``row`` for ``n`` steps from now, and the
        offset [m] that takes those positions into the vehicle's current frame (its leaders
        forecast ``depth`` deep, :meth:`hard_stop`)."""
        obs, net = self.obs, self.net
        vid = int(obs.ids[row])
        seg = int(obs.seg[row])
        got = self._plan_states(row, n)
        if got is not None:
            (s, v, a), off = got
            pl = self.plans[vid]
            if s.size < n:
                x_line = self._line_past_box_m(pl.move)
                m = n - s.size + 1
                x_hard = np.minimum(self.hard_stop(row, n, depth)[s.size - 1:] - off, x_line)
                rest = free_rollout(self.p, float(s[-1]), float(v[-1]), float(a[-1]),
                                    x_line, m, x_hard)
                s, v, a = (np.concatenate([x, r[1:]]) for x, r in zip((s, v, a), rest,
                                                                      strict=True))
            return (s, v, a), off
        nxt = int(obs.next_seg[row])
        if self.committed.get(vid) == seg:
            move = int(net.move_straight[seg]) if net.next_straight[seg] == nxt else int(
                net.move_right[seg])
            x_line = self._line_past_box_m(move)
        elif nxt >= 0 and not self.exit_seg[seg]:
            x_line = -self.p.hold_margin_m
        else:
            x_line = np.inf
        motion = free_rollout(self.p, float(obs.s_m[row]), float(obs.v_mps[row]),
                              float(obs.a_mps2[row]), x_line, n,
                              np.minimum(self.hard_stop(row, n, depth), x_line))
        return motion, 0.0

    def _invariant_ok(self, f: Motion, lead: Motion) -> BoolArray:
        """:func:`invariant_ok` with this forecast's settings."""
        return invariant_ok(self.p, self.s_hw, f, lead)

    def leader_ok(self, row: int, f: Motion) -> bool:
        """The plan ``f`` (the vehicle's current frame) against its lane leader's forecast."""
        lr = int(self.obs.leader[row])
        if lr < 0:
            return True
        (s_l, v_l, a_l), off = self.motion(lr, f[0].size)
        shift = float(self.obs.leader_s_m[row]) - float(self.obs.s_m[lr]) + off
        return bool(np.all(self._invariant_ok(f, (s_l + shift, v_l, a_l))))

    def merge_ok(self, vid: int, seg: int, move: int, f: Motion) -> bool:
        """The plan ``f`` (approach frame of ``move``) and every granted plan of another
        approach into the same exit keep the invariant and the headway on the exit lane, in
        both orders, from when the one ahead is in the box."""
        net = self.net
        to = net.movements[move].to_segment
        len_f = float(net.move_length_m[move])
        e_f = f[0] - len_f  # position relative to the box's exit edge [m]
        n = e_f.size
        for oid, pl in self.plans.items():
            if oid == vid or pl.approach == seg or net.movements[pl.move].to_segment != to:
                continue
            row = self.row_of.get(oid)
            if row is None:
                continue
            (s_o, v_o, a_o), _off = self.motion(row, n)  # a plan holder's: its plan frame
            len_o = float(net.move_length_m[pl.move])
            e_o = s_o - len_o
            f_behind = e_f <= e_o
            both = np.where(f_behind, e_o >= -len_o, e_f >= -len_f)
            if not both.any():
                continue
            ok_f = self._invariant_ok((e_f, f[1], f[2]), (e_o, v_o, a_o))
            ok_o = self._invariant_ok((e_o, v_o, a_o), (e_f, f[1], f[2]))
            if not np.all(np.where(f_behind, ok_f, ok_o)[both]):
                return False
        return True

    def plan_ok(self, row: int, vid: int, seg: int, move: int, f: Motion) -> bool:
        """Both checks of the module docstring."""
        return self.leader_ok(row, f) and self.merge_ok(vid, seg, move, f)


__all__ = ["Forecast", "Motion", "invariant_ok"]
