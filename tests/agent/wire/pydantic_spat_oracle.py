"""TEST ORACLE: the pydantic SPaT message models as ``agent/wire/spat_model.py`` had them before
the msgspec structs (as of main 529a69c), so that ``tests/agent/wire/test_codec_oracle.py`` can
check that the msgspec codec refuses and accepts exactly what pydantic did for the nested SPaT
of :class:`wire.SpatWireMsg`, and ``tests/agent/wire/test_spat_structs.py`` that both spell the
same fields and bounds. Not imported by any production module. One change: ``status`` is
serialised sorted by name (the msgspec encoder sorts sets), not in bit order; the order of a
set's elements is not content.
"""

# ruff: noqa: D101
from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_serializer

from agent.wire.spat_model import (
    DSECOND_MAX,
    MINUTE_OF_YEAR_MAX,
    MSG_COUNT_MAX,
    SPAT_SCHEMA_VERSION,
    TIME_MARK_UNKNOWN,
    IntersectionStatusFlag,
    MovementPhaseState,
)


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


TimeMark = int


class TimeChangeDetails(_Frozen):
    start_time: TimeMark | None = Field(default=None, ge=0, le=TIME_MARK_UNKNOWN)
    min_end_time: TimeMark = Field(ge=0, le=TIME_MARK_UNKNOWN)
    max_end_time: TimeMark | None = Field(default=None, ge=0, le=TIME_MARK_UNKNOWN)
    likely_time: TimeMark | None = Field(default=None, ge=0, le=TIME_MARK_UNKNOWN)
    confidence: int | None = Field(default=None, ge=0, le=15)
    next_time: TimeMark | None = Field(default=None, ge=0, le=TIME_MARK_UNKNOWN)


class MovementEvent(_Frozen):
    event_state: MovementPhaseState
    timing: TimeChangeDetails | None = None


class MovementState(_Frozen):
    signal_group: int = Field(ge=1, le=255)
    movement_name: str | None = None
    state_time_speed: tuple[MovementEvent, ...] = Field(min_length=1)


class IntersectionReferenceId(_Frozen):
    region: int | None = Field(default=None, ge=0, le=65535)
    id: int = Field(ge=0, le=65535)


class IntersectionState(_Frozen):
    name: str | None = None
    id: IntersectionReferenceId
    revision: int = Field(ge=0, le=MSG_COUNT_MAX)
    status: frozenset[IntersectionStatusFlag]
    moy: int | None = Field(default=None, ge=0, le=MINUTE_OF_YEAR_MAX)
    time_stamp: int | None = Field(default=None, ge=0, le=DSECOND_MAX)
    states: tuple[MovementState, ...] = Field(min_length=1)

    @field_serializer("status")
    def _serialize_status(self, status: frozenset[IntersectionStatusFlag]) -> list[str]:
        return sorted(f.value for f in status)


class SpatMessage(_Frozen):
    schema_version: Literal[1] = SPAT_SCHEMA_VERSION
    moy: int | None = Field(default=None, ge=0, le=MINUTE_OF_YEAR_MAX)
    name: str | None = None
    intersections: tuple[IntersectionState, ...] = Field(min_length=1)


MODELS: dict[str, type[BaseModel]] = {
    m.__name__: m for m in (TimeChangeDetails, MovementEvent, MovementState,
                            IntersectionReferenceId, IntersectionState, SpatMessage)
}
"""The old model by the name of its msgspec struct in :mod:`agent.wire.spat_model`."""
