"""Offsets of a coordinated fixed-time plan: coordinate descent on a cyclic flow-profile model.

The delay of a plan is estimated with a deterministic cyclic flow-profile model in the manner
of TRANSYT (D.I. Robertson, 1969, "TRANSYT: a traffic network study tool", RRL Report LR 253;
here without platoon dispersion): time is cut into 1 s bins over one cycle ``C``; every approach
(a segment ending at a stop line) has an arrival profile, a queue and a departure profile.

* Entry approaches receive their demand uniformly (the mean of a Poisson stream).
* Every other approach receives the departure profiles of the approaches that feed it, times
  the share that continues into it (straight ``1 - p`` or right turn ``p``, as
  :func:`simulator_bridge.baselines.signal_plan.segment_flows_veh_h`), shifted by the free travel
  time at
  the speed limit from the upstream stop line to its own (box path + segment length).
* An approach discharges its queue at the saturation flow during its *effective* green: it
  starts ``STARTUP_LOST_S`` after the green onset and lasts ``g = G + A + A_R - l``
  (:mod:`simulator_bridge.baselines.signal_plan`).
* The profiles are iterated over ``ITERATIONS`` cycles, carrying the queues, so that every
  approach sees its upstream's settled departures and an oversaturated approach's growing queue
  adds to the delay.

The objective is the mean queueing delay per vehicle and approach in the last cycle [s]: the
time spent waiting beyond the free-flow travel at the speed limit.

:func:`search_offsets` runs coordinate descent: for each intersection in turn, every offset of
the grid ``0, step, 2 step, ... < C`` is tried with the others fixed (all candidates of one
intersection evaluated in one vectorised batch) and the best kept; sweeps repeat until no
offset changes or ``sweeps`` is reached. Offsets of both road directions are coupled through
the shared intersections, so every approach (both directions of travel, both axes) counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agent.arrays import FloatArray, IntArray
from agent.design.network import Network
from agent.scenario.controllers import BaselineSpec
from agent.scenario.specs import DemandSpec
from simulator_bridge.baselines.signal_plan import SignalPlan

__all__ = ["FlowProfileModel", "search_offsets"]

#: Start-up lost time at the beginning of each green [s] (the rest of l is lost at the end).
STARTUP_LOST_S = 2.0
#: Cycles the profiles are iterated before the delay is read.
ITERATIONS = 6


@dataclass
class FlowProfileModel:
    """The cyclic flow-profile model of one network, demand and plan timing (1 s bins)."""

    cycle_bins: int
    approach_seg: IntArray  # (A,) segment index of each approach
    approach_inter: IntArray  # (A,) its intersection
    approach_axis: IntArray  # (A,) 0 horizontal, 1 vertical
    entry_rate: FloatArray  # (A,) uniform arrivals [veh/bin] (entries), else 0
    sources: list[tuple[int, int, float, int]]  # (to approach, from approach, share, shift bins)
    local_green: NDArray[np.bool_]  # (A, C) effective green in intersection-local time
    sat_per_bin: float  # saturation flow [veh/bin]
    mean_flow: FloatArray  # (A,) flow [veh/bin]

    @classmethod
    def build(
        cls,
        net: Network,
        demand: DemandSpec,
        spec: BaselineSpec,
        plan: SignalPlan,
        speed_limit_mps: float,
    ) -> FlowProfileModel:
        """Model of ``net`` under ``demand`` with ``plan``'s cycle and greens."""
        from simulator_bridge.baselines.signal_plan import segment_flows_veh_h

        c = int(round(plan.cycle_s))
        if abs(c - plan.cycle_s) > 1e-9:
            raise ValueError(f"cycle_s={plan.cycle_s} must be a whole number of seconds")
        appr = np.array([s.index for s in net.segments if s.downstream >= 0], dtype=np.int64)
        pos = {int(s): k for k, s in enumerate(appr)}
        q = segment_flows_veh_h(net, demand) / 3600.0
        entry = np.zeros(appr.size)
        for e in net.entries:
            entry[pos[e]] = demand.rate_veh_h / 3600.0
        p = demand.right_turn_share
        sources = []
        for u in appr:
            st, rt = int(net.next_straight[u]), int(net.next_right[u])
            for nxt, mv, share in (
                (st, int(net.move_straight[u]), 1.0 - p if rt >= 0 else 1.0),
                (rt, int(net.move_right[u]), p),
            ):
                if nxt < 0 or nxt not in pos or share <= 0:
                    continue
                travel = (net.move_length_m[mv] + net.length_m[nxt]) / speed_limit_mps
                sources.append((pos[nxt], pos[int(u)], share, int(round(travel)) % c))
        inter = np.array([net.segments[s].downstream for s in appr], dtype=np.int64)
        axis = np.array([int(net.segments[s].axis) for s in appr], dtype=np.int64)
        greens = plan.greens()
        lost = spec.lost_time_per_phase_s
        start_v = greens[:, 0] + plan.amber_s + plan.all_red_s
        local = np.zeros((appr.size, c), dtype=bool)
        t = np.arange(c) + 0.5  # bin centres
        for k in range(appr.size):
            i, a = inter[k], axis[k]
            g_eff = max(greens[i, a] + plan.amber_s + plan.all_red_s - lost, 0.0)
            start = (0.0 if a == 0 else start_v[i]) + min(STARTUP_LOST_S, lost)
            rel = np.mod(t - start, c)
            local[k] = rel < g_eff
        return cls(
            cycle_bins=c,
            approach_seg=appr,
            approach_inter=inter,
            approach_axis=axis,
            entry_rate=entry,
            sources=sources,
            local_green=local,
            sat_per_bin=spec.saturation_flow_veh_h / 3600.0,
            mean_flow=q[appr],
        )

    def green_mask(self, offsets_bins: IntArray) -> NDArray[np.bool_]:
        """``(B, A, C)`` absolute-time effective greens for ``(B, I)`` integer offsets."""
        c = self.cycle_bins
        off = np.asarray(offsets_bins, dtype=np.int64)[:, self.approach_inter]  # (B, A)
        idx = np.mod(np.arange(c)[None, None, :] - off[:, :, None], c)  # (B, A, C)
        return np.take_along_axis(
            np.broadcast_to(self.local_green, (off.shape[0], *self.local_green.shape)), idx, 2
        )

    def mean_delay_s(self, offsets_bins: ArrayLike) -> FloatArray:
        """Mean queueing delay per vehicle and approach [s] for each row of ``(B, I)`` offsets."""
        off = np.atleast_2d(np.asarray(offsets_bins, dtype=np.int64))
        green = self.green_mask(off)
        b, a, c = green.shape
        dep = np.broadcast_to(self.mean_flow[None, :, None], (b, a, c)).copy()
        queue = np.zeros((b, a))
        to = np.array([s[0] for s in self.sources], dtype=np.int64)
        frm = np.array([s[1] for s in self.sources], dtype=np.int64)
        share = np.array([s[2] for s in self.sources])
        shift = np.array([s[3] for s in self.sources], dtype=np.int64)
        # Arrival at bin k from a source = its departure at bin k - shift.
        src_idx = np.mod(np.arange(c)[None, :] - shift[:, None], c)  # (S, C)
        delay = np.zeros(b)
        for _ in range(ITERATIONS):
            arr = np.broadcast_to(self.entry_rate[None, :, None], (b, a, c)).copy()
            contrib = share[None, :, None] * np.take_along_axis(
                dep[:, frm, :], np.broadcast_to(src_idx, (b, *src_idx.shape)), 2
            )
            rows: Any = (slice(None), to)  # numpy stubs do not type a slice in the index
            np.add.at(arr, rows, contrib)
            delay = np.zeros(b)
            new_dep = np.empty_like(dep)
            for k in range(c):
                queue += arr[:, :, k]
                out = np.where(green[:, :, k], np.minimum(queue, self.sat_per_bin), 0.0)
                queue -= out
                new_dep[:, :, k] = out
                delay += queue.sum(axis=1)
            dep = new_dep
        vehicles = float(self.mean_flow.sum()) * c
        return delay / max(vehicles, 1e-12)


def search_offsets(
    model: FlowProfileModel,
    start_offsets_s: ArrayLike,
    step_s: float,
    sweeps: int,
) -> tuple[FloatArray, float, dict[str, object]]:
    """Coordinate descent over the offset grid from ``start_offsets_s`` (rounded to the grid).

    Returns the offsets [s], their model delay [s] and a log (evaluations, sweeps, delay after
    each sweep).
    """
    c = model.cycle_bins
    step = max(1, int(round(step_s)))
    grid = np.arange(0, c, step, dtype=np.int64)
    cur = np.mod(np.round(np.asarray(start_offsets_s, float) / step) * step, c).astype(np.int64)
    n_i = cur.size
    best = float(model.mean_delay_s(cur[None, :])[0])
    history = [round(best, 4)]
    evals = 1
    done = 0
    for _ in range(sweeps):
        changed = False
        for i in range(n_i):
            cand = np.repeat(cur[None, :], grid.size, axis=0)
            cand[:, i] = grid
            d = model.mean_delay_s(cand)
            evals += grid.size
            k = int(np.argmin(d))
            if d[k] < best - 1e-9:
                best = float(d[k])
                cur = cand[k].copy()
                changed = True
        done += 1
        history.append(round(best, 4))
        if not changed:
            break
    log: dict[str, object] = {
        "grid_step_s": step,
        "sweeps": done,
        "evaluations": evals,
        "model_delay_s_per_sweep": history,
    }
    return cur.astype(np.float64), best if math.isfinite(best) else math.inf, log
