"""Signal plans of the baselines: approach flows, Webster's cycle and splits, degree of saturation.

Approach flows
--------------
Every entry road receives ``demand.rate_veh_h``; at an intersection where an approach has a
right turn a share ``right_turn_share`` of its flow turns right, the rest goes straight. The flow
``q`` of every segment solves ``q = q_entry + P q`` (``P[to, from]`` = the share of ``from``'s
flow that continues into ``to``), a linear system that also covers right-turn loops around a
block. The flow of an approach is the flow of its segment (straight + turning vehicles share
the single lane).

Webster's method (F.V. Webster, 1958, "Traffic signal settings", Road Research Technical Paper
39, HMSO London)
-----------------
Per intersection ``i`` with two phases (horizontal, vertical) and single-lane approaches, the
flow ratio of a phase is ``y = q / s`` with the saturation flow ``s``
(``baseline.saturation_flow_veh_h``, default 1800 veh/h of green per lane, the usual planning
value for a through lane), ``Y_i = y_h + y_v`` and the lost time ``L = 2 l``
(``l = baseline.lost_time_per_phase_s``). The optimum cycle is

    C0 = (1.5 L + 5) / (1 - Y)

The grid is coordinated, so one common cycle serves every intersection: the largest ``C0`` of
the intersections (the critical one), clipped to ``[min_cycle_s, max_cycle_s]`` and rounded up
to a whole second. Effective greens are shared in proportion to the flow ratios,
``g_k = (C - L) y_k / Y``; the displayed green is ``G_k = g_k + l - amber - all_red`` (effective
green = green + amber + all-red - lost time), at least ``baseline.min_green_s``.

Degree of saturation of an approach: ``x = q / (s g / C)`` (flow over capacity).

Plan timeline of intersection ``i`` (local time ``tc = (t - offset_i) mod C``): horizontal green
``[0, G_h)``, amber ``[G_h, G_h + A)``, all-red ``A_R``; vertical green from
``G_h + A + A_R`` for ``G_v``, its amber, all-red until ``C``
(:func:`plan_signal_timing`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from agent.arrays import FloatArray
from agent.design.network import Network
from agent.scenario.controllers import BaselineSpec
from agent.scenario.specs import DemandSpec
from simulator_bridge.baselines.lights import SignalState
from simulator_bridge.plant import compiled as _compiled

__all__ = [
    "FixedTimeLights",
    "SignalPlan",
    "WebsterError",
    "approach_flows_veh_h",
    "degree_of_saturation",
    "paper_plan",
    "plan_signal_timing",
    "segment_flows_veh_h",
    "webster_cycle_s",
    "webster_plan",
]

_DECIMALS = 6  # switching instants resolved to 1 us (as lights.signal_state)


class WebsterError(ValueError):
    """Webster's method has no solution (flow ratios sum to 1 or more)."""


class SignalPlan(BaseModel):
    """A coordinated two-phase fixed-time plan of every intersection (index order)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    cycle_s: float = Field(gt=0, description="Common cycle [s]")
    amber_s: float = Field(ge=0, description="Amber after each green [s]")
    all_red_s: float = Field(ge=0, description="All-red after each amber [s]")
    intersections: tuple[str, ...] = Field(description="Intersection ids, index order")
    green_h_s: tuple[float, ...] = Field(description="Horizontal green per intersection [s]")
    green_v_s: tuple[float, ...] = Field(description="Vertical green per intersection [s]")
    offsets_s: tuple[float, ...] = Field(
        description="Time the horizontal green starts, per intersection, in [0, cycle) [s]"
    )
    method: str = Field(description="How cycle, splits and offsets were obtained")
    details: dict[str, object] = Field(
        default_factory=dict, description="Inputs and outcome of the method (JSON-ready)"
    )

    @model_validator(mode="after")
    def _check(self) -> SignalPlan:
        n = len(self.intersections)
        for name in ("green_h_s", "green_v_s", "offsets_s"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} values, expected {n}")
        inter = 2.0 * (self.amber_s + self.all_red_s)
        for k, (gh, gv) in enumerate(zip(self.green_h_s, self.green_v_s, strict=True)):
            total = gh + gv + inter
            if gh <= 0 or gv <= 0 or abs(total - self.cycle_s) > 1e-6:
                raise ValueError(
                    f"intersection {self.intersections[k]}: green_h_s={gh} + green_v_s={gv} + "
                    f"2*(amber+all_red)={inter} must equal cycle_s={self.cycle_s} (greens > 0)"
                )
        return self

    def with_offsets(self, offsets_s: ArrayLike, method: str, **details: object) -> SignalPlan:
        """A copy with other offsets (wrapped to [0, cycle)), method and extra details."""
        off = np.mod(np.asarray(offsets_s, dtype=np.float64), self.cycle_s)
        return SignalPlan.model_validate(
            {
                **self.model_dump(),
                "offsets_s": tuple(round(float(o), 6) for o in off),
                "method": method,
                "details": {**self.details, **details},
            }
        )

    def greens(self) -> FloatArray:
        """Displayed greens as an ``(I, 2)`` array [s] (column 0 horizontal, 1 vertical)."""
        return np.column_stack([self.green_h_s, self.green_v_s]).astype(np.float64)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready description (``summary.json["runs"][c]["signal_plan"]``)."""
        return {
            "cycle_s": self.cycle_s,
            "amber_s": self.amber_s,
            "all_red_s": self.all_red_s,
            "method": self.method,
            "intersections": {
                i: {"green_h_s": round(gh, 3), "green_v_s": round(gv, 3), "offset_s": round(o, 3)}
                for i, gh, gv, o in zip(
                    self.intersections, self.green_h_s, self.green_v_s, self.offsets_s, strict=True
                )
            },
            **self.details,
        }


# ---------------------------------------------------------------------------- flows
def segment_flows_veh_h(net: Network, demand: DemandSpec) -> FloatArray:
    """Mean flow [veh/h] of every segment under the scenario's demand (see module note)."""
    n = len(net.segments)
    p = np.zeros((n, n))
    share = demand.right_turn_share
    for s in range(n):
        st, rt = int(net.next_straight[s]), int(net.next_right[s])
        if rt >= 0:
            p[rt, s] += share
            if st >= 0:
                p[st, s] += 1.0 - share
        elif st >= 0:
            p[st, s] += 1.0
    q_entry = np.zeros(n)
    q_entry[net.entries] = demand.rate_veh_h
    return np.asarray(np.linalg.solve(np.eye(n) - p, q_entry), dtype=np.float64)


def approach_flows_veh_h(net: Network, demand: DemandSpec) -> FloatArray:
    """``(I, 2)`` flows [veh/h] of each intersection's horizontal and vertical approach."""
    q = segment_flows_veh_h(net, demand)
    return np.array([[q[i.approach_h], q[i.approach_v]] for i in net.intersections])


# ---------------------------------------------------------------------------- Webster
def webster_cycle_s(lost_time_s: float, flow_ratio_sum: float) -> float:
    """Webster's optimum cycle ``C0 = (1.5 L + 5) / (1 - Y)`` [s]; ``lost_time_s`` = L [s]."""
    if not flow_ratio_sum < 1.0:
        raise WebsterError(
            f"flow ratios sum to Y={flow_ratio_sum:.3f} >= 1: demand exceeds the intersection's "
            "capacity at this saturation flow, no cycle serves it"
        )
    return (1.5 * lost_time_s + 5.0) / (1.0 - flow_ratio_sum)


def webster_plan(net: Network, demand: DemandSpec, spec: BaselineSpec) -> SignalPlan:
    """Common cycle and per-intersection splits by Webster's method; offsets 0 (search later)."""
    q = approach_flows_veh_h(net, demand)
    s = spec.saturation_flow_veh_h
    y = q / s
    big_y = y.sum(axis=1)
    lost = 2.0 * spec.lost_time_per_phase_s
    c0 = np.array([webster_cycle_s(lost, float(yy)) for yy in big_y])
    inter = 2.0 * (spec.amber_s + spec.all_red_s)
    c_min = max(spec.min_cycle_s, inter + 2.0 * spec.min_green_s)
    cycle = float(math.ceil(min(max(float(c0.max()), c_min), max(spec.max_cycle_s, c_min))))
    # Effective greens in proportion to the flow ratios, displayed green = g + l - amber - all-red.
    g_eff = (cycle - lost) * y / big_y[:, None]
    green = g_eff + spec.lost_time_per_phase_s - spec.amber_s - spec.all_red_s
    # Enforce the minimum green, keeping the cycle: take the shortfall from the other phase.
    avail = cycle - inter
    green[:, 0] = np.clip(green[:, 0], spec.min_green_s, avail - spec.min_green_s)
    green[:, 1] = avail - green[:, 0]
    green = np.round(green, 3)
    green[:, 1] = avail - green[:, 0]
    details = {
        "saturation_flow_veh_h": s,
        "lost_time_per_phase_s": spec.lost_time_per_phase_s,
        "webster_c0_s": {
            i.id: round(float(c), 3) for i, c in zip(net.intersections, c0, strict=True)
        },
        "critical_intersection": net.intersections[int(np.argmax(c0))].id,
        "flow_ratio_sum": {
            i.id: round(float(v), 4) for i, v in zip(net.intersections, big_y, strict=True)
        },
        "approach_flows_veh_h": {
            i.id: [round(float(a), 2), round(float(b), 2)]
            for i, (a, b) in zip(net.intersections, q, strict=True)
        },
        "cycle_limits_s": [c_min, spec.max_cycle_s],
    }
    return SignalPlan(
        cycle_s=cycle,
        amber_s=spec.amber_s,
        all_red_s=spec.all_red_s,
        intersections=tuple(i.id for i in net.intersections),
        green_h_s=tuple(float(g) for g in green[:, 0]),
        green_v_s=tuple(float(g) for g in green[:, 1]),
        offsets_s=tuple(0.0 for _ in net.intersections),
        method="webster",
        details=details,
    )


def paper_plan(net: Network, spec: BaselineSpec, offsets_s: ArrayLike) -> SignalPlan:
    """The paper's plan (``cycle_s``, ``green_s`` both flows) with the given offsets [s]."""
    n = len(net.intersections)
    return SignalPlan(
        cycle_s=spec.cycle_s,
        amber_s=spec.amber_s,
        all_red_s=spec.all_red_s,
        intersections=tuple(i.id for i in net.intersections),
        green_h_s=(spec.green_s,) * n,
        green_v_s=(spec.green_s,) * n,
        offsets_s=tuple(float(o) for o in np.mod(np.asarray(offsets_s, float), spec.cycle_s)),
        method="paper: 60 s cycle, 25 s green per flow, green wave along the horizontal roads",
    )


def degree_of_saturation(
    plan: SignalPlan,
    flows_veh_h: FloatArray,
    spec: BaselineSpec,
    green_s: FloatArray | None = None,
    cycle_s: ArrayLike | None = None,
) -> dict[str, object]:
    """Per approach ``x = q / (s g / C)`` with effective green ``g = G + A + A_R - l``.

    ``green_s``: ``(I, 2)`` displayed greens per cycle [s] and ``cycle_s`` (scalar or ``(I,)``)
    cycles [s] to use instead of the plan's (e.g. the mean green and cycle an actuated
    controller gave). Returns ``{"approaches": {"I00-h": x, ...}, "max": x_max,
    "max_approach": id, "over_1": [ids with x > 1], ...}``.
    """
    g_disp = plan.greens() if green_s is None else np.asarray(green_s, dtype=np.float64)
    cyc = np.asarray(plan.cycle_s if cycle_s is None else cycle_s, dtype=np.float64)
    cyc = np.broadcast_to(cyc.reshape(-1, 1) if cyc.ndim else cyc, g_disp.shape)
    g_eff = np.maximum(g_disp + plan.amber_s + plan.all_red_s - spec.lost_time_per_phase_s, 1e-9)
    cap = spec.saturation_flow_veh_h * g_eff / cyc
    x = flows_veh_h / cap
    approaches = {}
    for k, inter in enumerate(plan.intersections):
        approaches[f"{inter}-h"] = round(float(x[k, 0]), 4)
        approaches[f"{inter}-v"] = round(float(x[k, 1]), 4)
    worst = max(approaches, key=lambda a: approaches[a])
    return {
        "approaches": approaches,
        "max": approaches[worst],
        "max_approach": worst,
        "over_1": sorted(a for a, v in approaches.items() if v > 1.0),
        "oversaturated": any(v > 1.0 for v in approaches.values()),
        "saturation_flow_veh_h": spec.saturation_flow_veh_h,
        "lost_time_per_phase_s": spec.lost_time_per_phase_s,
    }


# ---------------------------------------------------------------------------- timing
def plan_signal_timing(
    t_s: float, plan: SignalPlan
) -> tuple[NDArray[np.str_], FloatArray, FloatArray]:
    """States, time left in them, and time until the crossing approach may go, ``(I, 2)``.

    ``crossing_green_in_s``: for an approach in amber or in the all-red after its own amber, the
    time [s] until the crossing approach's green starts (remaining amber + all-red, or remaining
    all-red); 0 otherwise. Boundaries belong to the next state (as
    :func:`simulator_bridge.baselines.lights.signal_state`).
    """
    c = plan.cycle_s
    a, ar = plan.amber_s, plan.all_red_s
    gh = np.asarray(plan.green_h_s)
    gv = np.asarray(plan.green_v_s)
    off = np.asarray(plan.offsets_s)
    tc0 = np.round(np.mod(t_s - off, c), _DECIMALS)
    tc0 = np.where(tc0 >= c, tc0 - c, tc0)
    start_v = gh + a + ar
    # Local time of each approach from the start of its own green.
    tc = np.column_stack([tc0, np.mod(tc0 - start_v, c)])
    tc = np.round(tc, _DECIMALS)
    tc = np.where(tc >= c, tc - c, tc)
    g = np.column_stack([gh, gv])
    green = tc < g
    amber = ~green & (tc < g + a)
    all_red_end = g + a + ar
    state = np.where(
        green,
        SignalState.GREEN.value,
        np.where(amber, SignalState.AMBER.value, SignalState.RED.value),
    ).astype(np.str_)
    remaining = np.where(green, g - tc, np.where(amber, g + a - tc, c - tc))
    crossing = np.where(
        amber, g + a - tc + ar, np.where(~green & (tc < all_red_end), all_red_end - tc, 0.0)
    )
    return state, remaining.astype(np.float64), crossing.astype(np.float64)


class FixedTimeLights:
    """A :class:`SignalPlan` behind the :class:`simulator_bridge.baselines.signalised.Lights`
    protocol."""

    def __init__(self, plan: SignalPlan) -> None:
        self.plan = plan
        self._gh = np.asarray(plan.green_h_s, dtype=np.float64)
        self._gv = np.asarray(plan.green_v_s, dtype=np.float64)
        self._off = np.asarray(plan.offsets_s, dtype=np.float64)
        self._k: Any = None  # simulator_bridge.baselines.kernels, on the first timing_codes

    def update(self, obs: object) -> None:
        """Fixed time: nothing to detect."""

    def timing(self, t_s: float) -> tuple[NDArray[np.str_], FloatArray, FloatArray]:
        """:func:`plan_signal_timing` of the plan."""
        return plan_signal_timing(t_s, self.plan)

    def timing_codes(self, t_s: float) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        """:meth:`timing` with the states as :data:`simulator_bridge.baselines.lights.STATE_CODES`
        (compiled, :func:`~simulator_bridge.baselines.kernels.plan_codes`)."""
        if self._k is None:
            self._k = _compiled.kernels("baselines.kernels")
        p = self.plan
        return self._k.plan_codes(
            float(t_s), p.cycle_s, p.amber_s, p.all_red_s, self._gh, self._gv, self._off
        )
