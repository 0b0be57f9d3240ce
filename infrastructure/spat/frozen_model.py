"""The pydantic base of the roadside's SPaT settings and schedule models (frozen, unknown fields
refused): the SPaT message itself is msgspec (:mod:`agent.wire.spat_model`)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

__all__ = ["_Frozen"]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
