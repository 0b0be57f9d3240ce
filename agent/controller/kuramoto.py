"""The paper's eight steps (Summary, Section II.D) for a batch of vehicles, pure numpy.

:class:`KuramotoController` keeps each vehicle's Kuramoto phase and runs, once per control tick,
for every vehicle given to it (a batch of one is the onboard agent's case):

1. a vehicle that just entered a segment selects its phase from its position (eq. grDef);
2. order parameter ``r, Psi`` over the vehicles it hears (topology) and projection ``Psi_i``;
3. spacing reset (eq. resetting) against the vehicles ahead on its segment;
4. arrival time ``T_i = (phi_p - Psi_i) / omega_n``;
5.-6. minimum-jerk tracker (analytic, QP when bounds bind) towards ``(0, v_d, 0)`` at ``T_i``;
7. Kuramoto update of the phase (eq. KuramotoMeanWn);
8. the jerk to apply now is returned.

The mean field may come from the batch itself (in-process simulator) or from outside (the agent
process passes the phases it received from its peers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import repeat
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agent.arrays import FloatArray, IntArray
from agent.controller.plan_bank import PlanBank
from agent.controller.segment_speeds import track_by_speed
from agent.coordination import phase as ph
from agent.coordination.communication import ALL_TO_ALL, Topology
from agent.coordination.communication import mean_field as topology_mean_field
from agent.safety.safe_following import stop_distance_m
from agent.tracker.batch import BatchTracker, TrackerBatchResult, TrackerPath
from agent.tracker.plan import predict_leader_constant_accel

if TYPE_CHECKING:
    from agent.design.network_design import Design
    from agent.tracker.params import TrackerParams



@dataclass(frozen=True)
class CoordinationParams:
    """Network-wide design values every vehicle shares."""

    wavelength_m: float
    speed_mps: float
    coupling_rad_s: float
    dt_s: float
    #: Margin epsilon of eq. resetting [rad]. The paper asks for "a very small number"; a reset
    #: phase then sits next to the unstable equilibrium between two beacons and needs about
    #: ln(2/epsilon)/(rK) seconds to leave it, pulling the mean field meanwhile. The arrival time
    #: uses the beacon, not the phase, so a larger margin changes no schedule, only how fast the
    #: reset phase locks.
    reset_epsilon_rad: float = ph.RESET_EPSILON_RAD
    #: Slot check before the stop line (:func:`slot_miss_mask`): a vehicle whose plan misses its
    #: slot by more than these tolerances while it can still stop is held for the next wave.
    slot_check: bool = True
    slot_tolerance_s: float = 0.1
    slot_tolerance_mps: float = 0.5
    #: Wavelength lambda_p of every segment [m] (a design_opt design); None = wavelength_m on
    #: every segment. The segment's desired speed is then v_p = omega_n lambda_p / 2 pi.
    segment_wavelengths_m: tuple[float, ...] | None = None

    @classmethod
    def from_design(cls, dsg: Design, dt_s: float) -> CoordinationParams:
        """The coordination parameters of a validated network design."""
        return cls(
            dsg.wavelength_m, dsg.speed_mps, dsg.coupling_rad_s, dt_s, dsg.reset_epsilon_rad,
            slot_tolerance_s=dt_s,
            segment_wavelengths_m=None
            if dsg.uniform_wavelength
            else tuple(float(x) for x in dsg.wavelengths_m),
        )

    @property
    def omega_rad_s(self) -> float:
        """Natural frequency ``omega_n = 2 pi v_d / lambda`` [rad/s]."""
        return ph.TWO_PI * self.speed_mps / self.wavelength_m


@dataclass(frozen=True)
class ControlOutput:
    """One tick's result for the vehicles of the batch (input row order)."""

    jerk_mps3: FloatArray
    path: IntArray  # TrackerPath codes
    time_to_go_s: FloatArray
    theta_rad: FloatArray  # phase after the Kuramoto update (segment frame, unwrapped)
    r: FloatArray  # coherence each vehicle used
    psi_rad: FloatArray  # mean phase each vehicle used, (-pi, pi]
    reset: NDArray[np.bool_]
    solve_time_s: FloatArray
    #: Vehicles held this tick for a later wave (phase pushed back by 2 pi), see slot_miss_mask.
    slot_miss: NDArray[np.bool_] | None = None
    #: Vehicles whose plan misses its slot (:func:`slot_off_mask`: the relaxed terminal error
    #: beyond the tolerances) and that were not held for a later wave this tick (too late to
    #: stop, or held once on this approach already): they will arrive off their slot.
    slot_late: NDArray[np.bool_] | None = None


_RELAXED = int(TrackerPath.RELAXED)


def slot_off_mask(
    time_to_go_s: FloatArray,
    path: IntArray,
    terminal_error: FloatArray,
    *,
    speed_mps: float | FloatArray,
    horizon_s: float,
    tolerance_s: float,
    tolerance_mps: float,
) -> NDArray[np.bool_]:
    """Vehicles whose plan misses its slot: the tracker had to relax the terminal condition
    (path RELAXED, only possible with ``T <= horizon``) and the planned arrival is off by more
    than ``tolerance_s`` of travel at ``v_d`` (``|s(T)| > v_d tolerance_s``) or
    ``tolerance_mps`` of speed."""
    relaxed = path == _RELAXED
    if not relaxed.any():  # the usual step: no relaxed plan, no miss
        return np.zeros(path.shape, dtype=bool)
    err = terminal_error  # NaN only on FALLBACK rows, which the RELAXED test excludes
    off = relaxed & (
        (np.abs(err[:, 0]) > speed_mps * tolerance_s) | (np.abs(err[:, 1]) > tolerance_mps)
    )
    return np.asarray(off & (time_to_go_s <= horizon_s + 1e-9), dtype=bool)


def slot_miss_mask(
    off: NDArray[np.bool_], state: FloatArray, *, brake_mps2: float, jerk_mps3: float
) -> NDArray[np.bool_]:
    """The vehicles of ``off`` (plans that cannot reach the slot, :func:`slot_off_mask`) that can
    still stop before the stop line.

    It can still be held if it is before the stop line and its jerk-limited stop from its
    speed *and acceleration* now (jerk ``-jerk_mps3`` until ``-brake_mps2``, then
    ``-brake_mps2``: :func:`agent.safety.safe_following.stop_distance_m`) ends there. Past
    that point it is committed. (``s + v^2 / (2 b) < 0`` alone, the test before, took a
    vehicle still accelerating, which needs the jerk limit's extra metres to start braking,
    for one that can stop.)
    """
    if not off.any():
        return off
    s, v, a = state[:, 0], state[:, 1], state[:, 2]
    d_stop = stop_distance_m(v, a, brake_mps2, jerk_mps3)
    can_stop = (s < 0.0) & (s + d_stop < 0.0)
    return np.asarray(off & can_stop, dtype=bool)


class KuramotoController:
    """Batched Kuramoto coordination plus minimum-jerk tracking."""

    def __init__(
        self, params: CoordinationParams, tracker: TrackerParams, offsets_rad: FloatArray
    ) -> None:
        self.params = params
        self.tracker_params = tracker
        self.tracker = BatchTracker(tracker)
        self.offsets_rad = np.asarray(offsets_rad, dtype=np.float64)
        lam_p = params.segment_wavelengths_m
        self._lam_p: FloatArray | None = None
        self._v_p: FloatArray | None = None
        if lam_p is not None:
            self._lam_p = np.asarray(lam_p, dtype=np.float64)
            self._v_p = params.omega_rad_s * self._lam_p / ph.TWO_PI
        self._theta: dict[int, float] = {}
        #: vehicle -> segment on which it was last held for a later wave (slot check)
        self._held: dict[int, int] = {}
        # Last applied plan of each vehicle: predicted positions at t + k dt, k = 1..H, in the
        # vehicle's own frame at planning time (used to predict it as somebody's leader).
        self._plan = PlanBank(tracker.horizon_steps)

    def forget(self, vehicle_id: int) -> None:
        """Drop a vehicle that left the network."""
        self._theta.pop(int(vehicle_id), None)
        self._held.pop(int(vehicle_id), None)
        self._plan.forget(int(vehicle_id))
        self.tracker.forget(int(vehicle_id))

    def defer(self, vehicle_id: int, segment: int) -> bool:
        """Move a vehicle held before its stop line to the next wave (phase one cycle back), at
        most once per segment (as the slot check); True if its phase moved."""
        vid = int(vehicle_id)
        if self._held.get(vid) == int(segment) or vid not in self._theta:
            return False
        self._held[vid] = int(segment)
        self._theta[vid] -= ph.TWO_PI
        return True

    def release_hold(self, vehicle_id: int) -> None:
        """Forget that the vehicle was held on its segment, so that the slot check may flag it
        again (its slot was re-granted by a scheduler)."""
        self._held.pop(int(vehicle_id), None)

    def phases(self, ids: IntArray) -> FloatArray:
        """Current phases (segment frame) of known vehicles, NaN for unknown ones."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        return np.fromiter(map(self._theta.get, ids.tolist(), repeat(np.nan, ids.size)),
                           np.float64, count=ids.size)

    def phase_of(self, vehicle_id: int) -> float:
        """Current phase (segment frame) of one vehicle, NaN if unknown (:meth:`phases` of
        one id, without the arrays)."""
        return self._theta.get(int(vehicle_id), math.nan)

    def set_phase(self, vehicle_id: int, theta_rad: float) -> None:
        """Seed a vehicle's phase (segment frame), e.g. a leader known only from its messages."""
        self._theta[int(vehicle_id)] = float(theta_rad)

    def plan_of(self, vehicle_id: int) -> FloatArray | None:
        """Last applied plan (positions at ``t + k dt``, own frame) of a vehicle, if any."""
        return self._plan.get(int(vehicle_id))

    def seed_plan(self, vehicle_id: int, plan_s_m: ArrayLike) -> None:
        """Set the plan of a vehicle known only from its messages (e.g. a leader)."""
        self._plan.set(int(vehicle_id), plan_s_m)

    def _predict_leaders(
        self, ids: IntArray, state: FloatArray, leader: IntArray, leader_s_m: FloatArray
    ) -> FloatArray | None:
        """Leader positions (N, H) over the horizon in each follower's frame.

        A leader that ran the tracker last tick is predicted by its own plan, shifted by one tick
        and anchored at its current position (the displacement along a plan does not depend on
        the frame, so this also holds across a segment change). A leader without a plan (it just
        entered) is predicted at constant acceleration, clipped to the speed bounds.
        """
        has = leader >= 0
        rows = has.nonzero()[0]
        if not rows.size:
            return None
        h = self._plan.h
        dt = self.params.dt_s
        out = np.full((ids.size, h), np.nan)
        lead_rows = leader[rows]
        prow = self._plan.rows(ids[lead_rows].tolist())
        with_plan = prow >= 0
        all_plan = bool(with_plan.all())  # the usual step: every leader planned last tick
        if all_plan or with_plan.any():
            pl = self._plan.take(prow if all_plan else prow[with_plan])
            disp = np.empty_like(pl)
            np.subtract(pl[:, 1:], pl[:, :1], out=disp[:, :-1])
            v_last = (pl[:, -1] - pl[:, -2]) / dt
            disp[:, -1] = disp[:, -2] + v_last * dt
            r = rows if all_plan else rows[with_plan]
            out[r] = leader_s_m[r, None] + disp
        if not all_plan:
            r = rows[~with_plan]
            lead_state = np.column_stack([leader_s_m[r], state[leader[r], 1], state[leader[r], 2]])
            out[r] = predict_leader_constant_accel(lead_state, self.tracker_params)
        return out

    def step(
        self,
        ids: IntArray,
        seg: IntArray,
        state: FloatArray,
        entered: NDArray[np.bool_],
        leader: IntArray,
        leader_s_m: FloatArray,
        leader_same_segment: NDArray[np.bool_],
        topology: Topology = ALL_TO_ALL,
        mean_field: tuple[float | FloatArray, float | FloatArray] | None = None,
        tracked: int | None = None,
    ) -> ControlOutput:
        """Run steps 1-8 for every vehicle of the batch.

        ``state`` is (N, 3) ``(s_m, v_mps, a_mps2)``; ``leader`` indexes rows of the batch (-1:
        none) and ``leader_s_m`` is the leader's position in the follower's frame.
        ``mean_field`` (r, Psi: one pair for every row, or per-vehicle arrays) replaces the
        batch's own order parameter when given.
        ``tracked`` (default N): the rows after the first ``tracked`` are context whose command
        nobody applies (the onboard agent's leader ghost row): the tracker does not roll the
        fallback law out for them (:meth:`agent.tracker.batch.BatchTracker.step` ``context``:
        their jerk is then NaN); everything else runs as for any row.
        """
        p = self.params
        n = ids.size
        if n == 0:
            z = np.zeros(0)
            return ControlOutput(z, np.zeros(0, np.int64), z, z, z, z, np.zeros(0, bool), z)
        s = state[:, 0]
        off = self.offsets_rad[seg]
        theta = self.phases(ids)
        new = entered | np.isnan(theta)
        # 1. phase selection on entering a segment.
        lam = p.wavelength_m if self._lam_p is None else self._lam_p[seg]
        theta = np.where(new, ph.position_to_phase(s, off, lam), theta)
        # 2. order parameter.
        # 3. spacing reset against the vehicles ahead on the same segment.
        # 4. arrival time; 7. the Kuramoto update (its result is kept after the tracker).
        r, psi, co = self._coordinate(theta, seg, s, off, topology, mean_field)
        reset, t_go = co.reset, co.time_to_go_s
        # 5.-6. tracker, with the leader predicted by its own last plan.
        if tracked is not None and not 0 < tracked <= n:
            raise ValueError(f"tracked={tracked} must be in 1..{n} (the batch's rows)")
        context = None if tracked is None or tracked == n else np.arange(n) >= tracked
        v_d, res = self._track(ids, seg, state, t_go, leader, leader_s_m, context)
        # 7. Kuramoto update.
        theta = co.theta_rad
        miss = np.zeros(n, dtype=bool)
        late = np.zeros(n, dtype=bool)
        if p.slot_check:
            theta, miss, late = self._hold_slot_misses(ids, seg, state, t_go, res, v_d, theta)
        self._theta.update(zip(ids.tolist(), theta.tolist(), strict=True))
        # 8. command.
        return ControlOutput(
            jerk_mps3=res.jerk_mps3,
            path=res.path,
            time_to_go_s=t_go,
            theta_rad=theta,
            r=_per_vehicle(r, n),
            psi_rad=_per_vehicle(psi, n),
            reset=reset,
            solve_time_s=res.solve_time_s,
            slot_miss=miss,
            slot_late=late,
        )


    def _coordinate(
        self,
        theta: FloatArray,
        seg: IntArray,
        s: FloatArray,
        off: FloatArray,
        topology: Topology,
        mean_field: tuple[float | FloatArray, float | FloatArray] | None,
    ) -> tuple[float | FloatArray, float | FloatArray, ph.CoordinationStep]:
        """Steps 2-4 and 7: the order parameter (the batch's own, all-to-all or by
        ``topology``, or ``mean_field`` when given), the spacing reset, the arrival time and
        the Kuramoto update, as ``(r, psi, step)``."""
        p = self.params
        r, psi = topology_mean_field(theta, topology) if mean_field is None else mean_field
        co = ph.coordination_step(
            theta, r, psi, seg, s, off, p.omega_rad_s, p.coupling_rad_s, p.dt_s,
            p.reset_epsilon_rad,
        )
        return r, psi, co

    def _track(
        self,
        ids: IntArray,
        seg: IntArray,
        state: FloatArray,
        t_go: FloatArray,
        leader: IntArray,
        leader_s_m: FloatArray,
        context: NDArray[np.bool_] | None = None,
    ) -> tuple[float | FloatArray, TrackerBatchResult]:
        """Steps 5-6: the tracker towards the arrival times ``t_go``, the leaders predicted by
        their own last plans (``context``: rows not rolled out on falling back, see
        :meth:`step`); records each vehicle's plan and returns ``(v_d, result)`` (the desired
        speed: the scenario's or per segment)."""
        p = self.params
        lead_pred = self._predict_leaders(ids, state, leader, leader_s_m)
        v_d: float | FloatArray = p.speed_mps if self._v_p is None else self._v_p[seg]
        if isinstance(v_d, float):
            res = self.tracker.step(ids, state, t_go, v_d, lead_pred, context)
        else:
            res = track_by_speed(self.tracker, ids, state, t_go, v_d, lead_pred, context)
        self._plan.set_many(ids.tolist(), res.trajectory[:, :, 0])
        return v_d, res

    def _hold_slot_misses(
        self,
        ids: IntArray,
        seg: IntArray,
        state: FloatArray,
        t_go: FloatArray,
        res: TrackerBatchResult,
        v_d: float | FloatArray,
        theta: FloatArray,
    ) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]]:
        """The slot check before the stop line: a vehicle that cannot make its slot waits for
        the next wave (its phase one cycle back); the tracker replans towards it next tick.
        Returns the phases, the mask of vehicles held this step and that of the vehicles off
        their slot not held (``ControlOutput.slot_late``)."""
        p = self.params
        tp = self.tracker_params
        off = slot_off_mask(t_go, res.path, res.terminal_error, speed_mps=v_d,
                            horizon_s=tp.horizon_s, tolerance_s=p.slot_tolerance_s,
                            tolerance_mps=p.slot_tolerance_mps)
        if not off.any():
            return theta, off, off.copy()
        miss = slot_miss_mask(off, state, brake_mps2=-tp.a_min_mps2, jerk_mps3=-tp.jerk_min_mps3)
        if miss.any():
            # At most one hold per vehicle and segment: a vehicle already held on this
            # approach keeps its (later) slot and is left to the tracker; pushing it back
            # again every tick cascades through its followers into a growing queue.
            held = self._held
            seg_l = seg.tolist()
            for j in np.flatnonzero(miss).tolist():
                if held.get(int(ids[j])) == seg_l[j]:
                    miss[j] = False
                else:
                    held[int(ids[j])] = seg_l[j]
        if miss.any():
            theta = theta.copy()
            theta[miss] -= ph.TWO_PI
        return theta, miss, off & ~miss

def _per_vehicle(x: float | FloatArray, n: int) -> FloatArray:
    """``x`` (a scalar or an (n,) array) as a fresh (n,) float array."""
    if isinstance(x, np.ndarray) and x.ndim:
        if x.shape == (n,):  # the usual case, without broadcast_to's cost (~5 us)
            return np.array(x, dtype=np.float64)
        return np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)).copy()
    return np.full(n, float(x))


__all__ = [
    "ControlOutput",
    "CoordinationParams",
    "KuramotoController",
    "TrackerPath",
    "slot_miss_mask",
    "slot_off_mask",
]
