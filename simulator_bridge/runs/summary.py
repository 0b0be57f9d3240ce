"""The summary of one run (``summary.json["runs"][controller]``): counts, means on the
energy-neutral boundary, safety, coherence, the controller's own blocks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray
from simulator_bridge.evaluation.metrics import (
    STOP_SPEED_MPS,
    delay_by_approach,
)
from simulator_bridge.evaluation.vehicle_outcomes import (
    VehicleOutcomes,
    wheel_work_fuel_g_per_j,
)
from simulator_bridge.runs.result import RunResult, entry_summary


def coherence_after_transient(coherence: FloatArray) -> float | None:
    """Mean ``r`` of the rows ``(t_s, r)`` from ``min(60 s, half the run)`` on; rows without a
    value (NaN, e.g. a step whose phases did not all arrive) are left out. None if none is left.
    """
    ok = coherence[np.isfinite(coherence).all(axis=1)] if coherence.size else coherence
    if ok.size == 0:
        return None
    late = ok[ok[:, 0] >= min(60.0, float(ok[:, 0].max()) / 2)]
    return round(float(late[:, 1].mean()), 6)


def summarize(res: RunResult) -> dict[str, object]:
    """The ``runs.<controller>`` block of ``summary.json``.

    Every vehicle of the counting window enters the delay and fuel means (an unfinished one
    completed at the free speed, :mod:`simulator_bridge.evaluation.vehicle_outcomes`);
    ``fuel_g_mean`` is
    the energy-neutral fuel, ``fuel_g_mean_raw`` the fuel burnt. The other per-vehicle means
    (stops, losses, entry wait) are over the counted vehicles' time in the network."""
    out_v = res.outcomes()
    m = _CountedMeans(out_v.counted)
    out: dict[str, object] = {
        **_vehicle_counts(res, out_v),
        **_fuel_means(res, out_v, m),
        **_time_means(res, out_v, m),
        **_run_figures(res, m),
    }
    if res.controller == "kuramoto":
        out["slot_misses"] = res.slot_misses
        out["slot_miss_vehicles"] = res.slot_miss_vehicles
    out.update(_delay_by_approach(res, out_v))
    out.update(res.safety.as_dict())
    out.update(entry_summary(res, out_v.counted))
    link = res.extra.get("entry_link")
    if isinstance(link, dict):  # the invariant covers the entry links too
        for key in ("collisions", "headway_violations"):
            if isinstance(out.get(key), int):
                out[key] = int(out[key]) + int(link[key])  # type: ignore[call-overload]
    for key in (
        "signal_plan", "degree_of_saturation", "baseline_plan", "supervisor", "entry_meter",
        "slot_reservation", "aim",
    ):
        if key in res.extra:
            out[key] = res.extra[key]
    return out


@dataclass(frozen=True)
class _CountedMeans:
    """Means and standard deviations over the counted vehicles (4 decimals; None if none)."""

    counted: NDArray[np.bool_]

    def mean(self, x: FloatArray) -> float | None:
        vals = x[self.counted]
        return None if vals.size == 0 else round(float(vals.mean()), 4)

    def std(self, x: FloatArray) -> float | None:
        return round(float(x[self.counted].std()), 4) if self.counted.any() else None


def _vehicle_counts(res: RunResult, out_v: VehicleOutcomes) -> dict[str, object]:
    """How many vehicles there were, finished, were counted and were left unfinished."""
    counted = out_v.counted
    unfinished = counted & out_v.unfinished
    return {
        "vehicles_total": int(res.arrival_s.size),
        "vehicles_finished": int(res.finished.sum()),
        "vehicles_counted": int(counted.sum()),
        "vehicles_in_window": int(counted.sum()),
        "vehicles_unfinished": int(unfinished.sum()),
        "counted_unfinished": int(unfinished.sum()),
        "unfinished_completion": out_v.completion,
    }


def _fuel_means(res: RunResult, out_v: VehicleOutcomes, m: _CountedMeans) -> dict[str, object]:
    """The energy-neutral and the raw fuel, with the boundary and the kinetic energy's price."""
    return {
        "fuel_g_mean": m.mean(out_v.fuel_g),
        "fuel_g_mean_raw": m.mean(out_v.fuel_g_raw),
        "fuel_g_std": m.std(out_v.fuel_g),
        "fuel_boundary": "energy-neutral: raw fuel + c_KE (E_entry - E_exit)",
        "fuel_ke_price_g_per_j": round(wheel_work_fuel_g_per_j(res.fuel_model, res.body), 10),
    }


def _time_means(res: RunResult, out_v: VehicleOutcomes, m: _CountedMeans) -> dict[str, object]:
    """Speeds at entry and exit, delay, travel time, entry wait, stops and energy losses."""
    entry_free_s = res.entry_free_s if res.entry_free_s is not None else 0.0
    admit_s = np.where(np.isfinite(res.admit_s), res.admit_s, res.t_end_s)
    return {
        "entry_speed_mps_mean": m.mean(out_v.entry_speed_mps),
        "exit_speed_mps_mean": m.mean(out_v.exit_speed_mps),
        "delay_s_per_km_mean": m.mean(out_v.delay_s_per_km),
        "delay_s_per_km_std": m.std(out_v.delay_s_per_km),
        "travel_time_s_mean": m.mean(out_v.travel_time_s),
        "entry_wait_s_mean": m.mean(np.clip(admit_s - res.arrival_s - entry_free_s, 0.0, None)),
        "delay_reference_speed_mps": res.delay_reference_speed_mps,
        "stop_speed_mps": STOP_SPEED_MPS,
        "stops_mean": m.mean(res.stops.astype(np.float64)) if res.stops is not None else None,
        "stopped_time_s_mean": m.mean(res.stopped_s) if res.stopped_s is not None else None,
        "energy_loss_kj_mean": {
            "brake": m.mean(res.brake_j / 1000.0),
            "drag": m.mean(res.drag_j / 1000.0),
            "rolling": m.mean(res.rolling_j / 1000.0),
        },
    }


def _run_figures(res: RunResult, m: _CountedMeans) -> dict[str, object]:
    """Coherence, tracker paths, the longest entry queue and the run's speed."""
    total_paths = sum(res.path_counts.values())
    return {
        "coherence_mean_after_transient": coherence_after_transient(res.coherence),
        "tracker_path_share": (
            {k: round(v / total_paths, 6) for k, v in res.path_counts.items()}
            if total_paths
            else {}
        ),
        "max_entry_queue": int(res.queue[:, 1].max()) if res.queue.size else 0,
        "wall_s": round(res.wall_s, 3),
        "steps": res.steps,
        "vehicle_steps": res.vehicle_steps,
        "vehicle_steps_per_s": round(res.vehicle_steps / max(res.wall_s, 1e-9), 1),
    }


def _delay_by_approach(res: RunResult, out_v: VehicleOutcomes) -> dict[str, object]:
    """``delay_by``: the delay per approach and movement of the counted finished vehicles
    (hop times are whole for finished vehicles only); empty without hop times or design."""
    done = out_v.counted & ~out_v.unfinished
    if res.hop_time_s is None or not done.any() or res.design is None:
        return {}
    return {
        "delay_by": delay_by_approach(
            res.design.network,
            res.demand.routes,
            res.demand.route_moves,
            res.hop_time_s,
            res.delay_reference_speed_mps,
            done,
        ),
        "delay_by_vehicles": "counted vehicles that finished",
    }
