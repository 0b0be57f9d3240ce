"""The settings of the roadside wave-slot manager (:mod:`infrastructure.slots.wave_node`): one
frozen, strict model resolved like every process's (flags, ``KV2X_*`` variables, a file
table ``[wave-slots]``; :mod:`agent.runtime.process_config`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import Field

from agent.runtime.process_config import PROCESS_MODELS, Cli, LogLevel, ProcessConfig

__all__ = ["WaveSlotsConfig"]


class WaveSlotsConfig(ProcessConfig):
    """The wave-slot manager (file table ``[wave-slots]``)."""

    log_level: LogLevel = "INFO"
    node_id: Annotated[str, Cli(flags=("--id", "--node-id"))] = Field("plant", strict=False)
    """Manager id: the ``<manager>`` chunk of the slot keys and the sender of the grants (the
    agents address it as their ``--roadside-id``)."""
    plant_id: str = Field("plant", strict=False)
    """The plant whose lockstep questions it answers."""
    vehicles: int = Field(12, ge=1, le=100_000)
    """The run's vehicles (ids ``0`` .. ``N-1``, the plant's cap)."""
    startup_timeout_s: float = Field(60.0, gt=0.0, allow_inf_nan=False)
    """How long to wait for the plant's design [s]."""
    idle_timeout_s: float = Field(0.2, gt=0.0, le=10.0, allow_inf_nan=False)
    """Wake-up period while nothing arrives (to see a stop) [s]."""
    report: Annotated[Path | None, Cli(metavar="FILE.json")] = Field(None, strict=False)
    """Write the counters here on exit."""


PROCESS_MODELS["wave-slots"] = WaveSlotsConfig
