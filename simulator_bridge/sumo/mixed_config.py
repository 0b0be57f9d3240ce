"""Choices of a mixed-traffic run (:class:`MixedConfig`), its penetrations and who is an agent."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from agent.arrays import BoolArray

#: The mixed-traffic scenario (lambda = 100 m), default of the penetration sweep.
MIXED_SCENARIO_FILE = Path(__file__).resolve().parents[1] / "scenarios" / "mixed.toml"
DEFAULT_PENETRATIONS = (0.0, 0.25, 0.5, 0.75, 1.0)


class MixedConfig(BaseModel):
    """Choices of a mixed-traffic run that the scenario does not fix."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    penetration: float = Field(ge=0.0, le=1.0, description="Share of Kuramoto agents [-]")
    seed: int = Field(default=0, ge=0, description="Seed of the agent draw")
    pacemaker_weight: float = Field(
        default=10.0,
        ge=0.0,
        le=1e6,
        description="Weight W of the roadside pacemaker in the mean field (0: agents only)",
    )
    amber_s: float = Field(default=2.0, gt=0.0, le=10.0, description="Amber duration [s]")
    min_green_s: float = Field(default=1.0, ge=0.0, le=60.0, description="Minimum green [s]")


def run_key(penetration: float) -> str:
    """``runs`` key of a penetration in ``summary.json``: ``mixed_0``, ``mixed_0.25``, ..."""
    return f"mixed_{penetration:g}"


def choose_agents(n: int, penetration: float, seed: int) -> BoolArray:
    """Agent mask of ``n`` vehicles: ``u_i < penetration`` with ``u ~ U[0, 1)`` seeded (nested
    across penetrations)."""
    if not 0.0 <= penetration <= 1.0:
        raise ValueError(f"penetration={penetration!r} outside [0, 1]")
    u = np.random.default_rng(seed).random(n)
    return u < penetration



def parse_penetrations(text: str) -> list[float]:
    """``"0,0.25,1"`` -> ``[0.0, 0.25, 1.0]`` (each in [0, 1], no duplicates)."""
    vals = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        v = float(part)
        if not 0.0 <= v <= 1.0 or not math.isfinite(v):
            raise ValueError(f"penetration {part!r} outside [0, 1]")
        vals.append(v)
    if not vals:
        raise ValueError(f"no penetration in {text!r}")
    if len(set(vals)) != len(vals):
        raise ValueError(f"duplicate penetrations in {text!r}")
    return vals


__all__ = [
    "DEFAULT_PENETRATIONS",
    "MIXED_SCENARIO_FILE",
    "MixedConfig",
    "choose_agents",
    "parse_penetrations",
    "run_key",
]
