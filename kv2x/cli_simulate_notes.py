"""The notes of ``kv2x simulate``'s summary.json: what the fuel model, the baselines and the
delay are."""

from __future__ import annotations


def summary_notes(speed_limit_mps: float) -> list[str]:
    """``summary['notes']``: what the fuel model, the baselines and the delay are."""
    return [
        "Fuel from a Willans-type optimal-line model of a 1.2 l gasoline engine "
        "(simulator_bridge/plant/fuel.py); the paper's own fuel map is not public.",
        "Baselines: original Gipps (1981) drivers (the paper used Aimsun's modified Gipps) "
        "at the speed limit times a per-driver factor N(1, 0.1) clipped to [0.8, 1.2]. "
        "baseline = fixed time timed for these drivers: saturation flow and lost time measured "
        "by a queue-discharge test in the plant (baseline_plan), Webster at that flow, then "
        "cycle, splits and offsets searched on calibration seeds and confirmed on held-out "
        "calibration seeds (runs.baseline.signal_plan); actuated = gap-out/max-out lights "
        "(runs.actuated.signal_plan). Both are checked against SUMO on the same plan and "
        "demand (`kv2x sumo run --controller all --compare`).",
        "The paper does not give v_d, S, K or the vehicle; ours are in the scenario. Delay is "
        f"measured against the road's speed limit ({speed_limit_mps} m/s) for every "
        "controller, not against the Kuramoto design speed v_d: a vehicle phase-locked at v_d "
        "has zero delay against v_d by construction.",
        "hbefa: the same trajectories driven through SUMO's emissionsDrivingCycle with "
        "HBEFA4/PC_petrol_Euro-4 at 1 Hz (simulator_bridge/sumo/hbefa.py), entry-queue waits at "
        "its "
        "idle rate: an independent fuel model beside ours (reduction_vs_best.hbefa_fuel).",
        "reduction = 1 - kuramoto/baseline (the `baseline` run); reduction_vs_best = 1 - "
        "kuramoto/best_baseline, the signal-controlled run with the lowest mean delay; "
        "kuramoto_slots_reduction_vs the same for kuramoto-slots (the half-wave slot scheduler) "
        "against the best baseline, aim and the paper's method.",
    ]


__all__ = ["summary_notes"]
