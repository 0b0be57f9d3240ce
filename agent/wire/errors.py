"""Why a payload was dropped (:class:`DropReason`) and the error that says so
(:class:`WireError`)."""

from __future__ import annotations

from enum import StrEnum


class DropReason(StrEnum):
    """Why a received payload was dropped (decode reasons first, then receive-filter reasons)."""

    MALFORMED = "malformed"
    """Not JSON, wrong structure or types, or a validation failure other than a range."""
    OVERSIZED = "oversized"
    """Payload above the byte limit (checked before parsing)."""
    UNKNOWN_VERSION = "unknown_version"
    """schema_version is an int other than :data:`SCHEMA_VERSION`."""
    OUT_OF_RANGE = "out_of_range"
    """A number outside its bounds (NaN/inf, negative speed, ...)."""
    SPOOFED = "spoofed"
    """An id in the payload differs from the id in the key expression."""
    UNKNOWN_KEY = "unknown_key"
    """Key expression not ours, or a kind with no registered model."""
    STALE = "stale"
    """stamp_ns older than now - max_age_ns, or ahead of now by more than max_skew_ns."""
    DUPLICATE = "duplicate"
    """Same seq as the last accepted message of the stream."""
    OUT_OF_ORDER = "out_of_order"
    """seq lower than the last accepted message of the stream."""
    FAR_AHEAD = "far_ahead"
    """seq more than the filter's window ahead of the last accepted message of the stream
    (never adopted: one forged message cannot capture a stream)."""


class WireError(Exception):
    """A payload that cannot become a message; ``reason`` says why, ``detail`` names the field,
    the value and the limit."""

    def __init__(self, reason: DropReason, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason
        self.detail = detail


class InvalidMessageError(WireError, ValueError):
    """A message that cannot be built: the check a receiver would make failed on construction
    (a ``ValueError``, as pydantic's ``ValidationError`` was); ``reason`` is the
    :class:`DropReason` a receiver would count."""
