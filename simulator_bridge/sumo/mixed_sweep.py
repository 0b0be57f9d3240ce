"""The penetration sweep of mixed traffic: :func:`run_mixed` at every penetration, and its plot."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from agent.scenario.model import Scenario
from simulator_bridge.sumo.config import SumoExportConfig
from simulator_bridge.sumo.mixed import run_mixed, summarize_mixed
from simulator_bridge.sumo.mixed_config import MixedConfig, run_key


def penetration_sweep(
    scenario: Scenario,
    penetrations: Sequence[float],
    out_dir: str | Path,
    *,
    cfg: SumoExportConfig | None = None,
    base: MixedConfig | None = None,
    sumo_home_dir: str | Path | None = None,
    backend: str = "libsumo",
) -> dict[str, dict[str, object]]:
    """:func:`run_mixed` at every penetration (same demand); ``runs`` of ``summary.json``."""
    base = base or MixedConfig(penetration=0.0)
    runs: dict[str, dict[str, object]] = {}
    for p in penetrations:
        mr = run_mixed(
            scenario,
            base.model_copy(update={"penetration": float(p)}),
            out_dir,
            cfg=cfg,
            sumo_home_dir=sumo_home_dir,
            backend=backend,
        )
        runs[run_key(p)] = summarize_mixed(mr)
        changes = Path(out_dir) / f"lights_{run_key(p)}.json"
        changes.write_text(
            json.dumps({"link_axes": mr.link_axes, "changes": mr.light_changes}) + "\n"
        )
    return runs


def plot_penetration(runs: dict[str, dict[str, object]], path: str | Path) -> Path:
    """Delay and fuel (all, agents, humans) against the penetration, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(runs.values(), key=lambda r: float(r["penetration"]))  # type: ignore[arg-type]
    pen = [float(r["penetration"]) for r in rows]  # type: ignore[arg-type]

    def series(key: str, cls: str | None) -> list[float]:
        out = []
        for r in rows:
            src = r if cls is None else r[cls]
            v = src.get(key)  # type: ignore[attr-defined]
            out.append(math.nan if v is None else float(v))
        return out

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in (
        (axes[0], "delay_s_per_km_mean", "delay [s/km]"),
        (axes[1], "fuel_g_mean", "fuel per vehicle [g]"),
    ):
        ax.plot(pen, series(key, None), "o-", label="all")
        ax.plot(pen, series(key, "agents"), "s--", label="Kuramoto agents")
        ax.plot(pen, series(key, "humans"), "^--", label="human drivers")
        ax.set_xlabel("penetration of Kuramoto agents P")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle("Mixed traffic in SUMO: SPaT lights from the Kuramoto mean phase")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


__all__ = [
    "penetration_sweep",
    "plot_penetration",
]
