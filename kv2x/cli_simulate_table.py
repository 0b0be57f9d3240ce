"""The table ``kv2x simulate`` prints: every run's metrics, the reductions against the best
baseline and, over seeds, their means and 95 % intervals."""

from __future__ import annotations


def print_seed_reductions(seeds_block: object) -> None:
    """The reductions against the best baseline over the seeds, if there are some."""
    if isinstance(seeds_block, dict) and "reduction_vs_best" in seeds_block:
        for name, blk in seeds_block["reduction_vs_best"].items():
            print(
                f"{name} reduction vs {seeds_block['best_baseline']} over seeds "
                f"{seeds_block['seeds']}: mean {100 * blk['mean']:.1f} %, 95 % CI +/- "
                f"{100 * (blk['ci95'] or 0):.1f} %"
            )


def print_table(
    runs: dict[str, object], reduction: object, best: str | None = None,
    slots_reduction: object = None,
) -> None:
    """Every run's metrics in a column, then the reductions (1 - kuramoto/best and, if given,
    1 - kuramoto-slots/best)."""
    keys = [
        ("vehicles_in_window", "vehicles in window"),
        ("vehicles_counted", "vehicles counted"),
        ("vehicles_unfinished", "of which unfinished"),
        ("fuel_g_mean", "fuel neutral [g]"),
        ("fuel_g_mean_raw", "fuel raw [g]"),
        ("exit_speed_mps_mean", "exit speed [m/s]"),
        ("hbefa", "HBEFA4 fuel [g] mean"),
        ("delay_s_per_km_mean", "delay [s/km] mean"),
        ("travel_time_s_mean", "travel time [s]"),
        ("entry_delay_s_mean", "entry delay [s]"),
        ("collisions", "collisions"),
        ("headway_violations", "headway violations"),
        ("conflicts", "conflicts"),
        ("pet_s_min", "PET min [s] (interp.)"),
        ("pet_s_p01", "PET 1% quantile [s]"),
        ("pet_share_lt_1s", "share PET < 1 s"),
        ("stops_mean", "stops per vehicle"),
        ("slot_misses", "slot misses"),
        ("wall_s", "wall [s]"),
    ]
    names = list(runs)
    print(f"{'':<22}" + "".join(f"{n:>16}" for n in names))
    for key, label in keys:
        row = []
        for n in names:
            r = runs[n]
            assert isinstance(r, dict)
            val = r.get(key)
            if isinstance(val, dict):  # the hbefa block
                val = val.get("fuel_g_mean", "skipped")
            row.append(f"{str(val):>16}")
        print(f"{label:<22}" + "".join(row))
    if isinstance(reduction, dict) and reduction:
        print(
            f"reduction (1 - kuramoto/{best}, the best baseline): "
            + ", ".join(f"{k} {100 * v:.1f}%" for k, v in reduction.items())
            + "   (paper: fuel 48%, delay 57%)"
        )
    if isinstance(slots_reduction, dict) and slots_reduction:
        print(
            f"reduction (1 - kuramoto-slots/{best}): "
            + ", ".join(f"{k} {100 * v:.1f}%" for k, v in slots_reduction.items())
        )
