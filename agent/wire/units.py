"""Units, bounds and ids of the wire format (no pydantic): the constants every message field is
checked against (spelt as msgspec types in :mod:`agent.wire.struct_units`), id validation
(:func:`validate_id`) and phase wrapping (:func:`wrap_phase`)."""

from __future__ import annotations

import math
import re
from typing import Final

SCHEMA_VERSION: Final = 2
"""Current wire schema version; messages carrying another version are UNKNOWN_VERSION
(2: the header carries the sender's ``epoch``)."""

PREFIX: Final = "kv2x"
MAX_ID_LEN: Final = 64
"""Maximum length of any id in a key expression or id field [characters]."""
MAX_PAYLOAD_BYTES: Final = 4096
"""Default payload limit [bytes], checked before parsing (a PhaseMsg is about 300 bytes)."""

TWO_PI: Final = 2.0 * math.pi
MAX_ABS_PHASE_RAD: Final = 1.0e6
"""Phases are wrapped; values beyond this magnitude lose too much precision to wrap [rad]."""
MAX_SPEED_MPS: Final = 100.0
MAX_ABS_S_M: Final = 1.0e5
MAX_ABS_ACCEL_MPS2: Final = 30.0
MAX_ABS_JERK_MPS3: Final = 100.0
MAX_ABS_OMEGA_RAD_S: Final = 100.0
MAX_GAP_M: Final = 1.0e5
MAX_T_S: Final = 1.0e9
MAX_INT64: Final = 2**63 - 1

_FORBIDDEN_ID_CHARS: Final = frozenset("/*$#?")
_WHITESPACE = re.compile(r"\s")


class InvalidIdError(ValueError):
    """An id that cannot be a key-expression chunk."""


def validate_id(value: str, what: str = "id") -> str:
    """Return ``value`` if it is a valid id, else raise :class:`InvalidIdError`.

    Valid: a ``str`` of 1..:data:`MAX_ID_LEN` characters without ``/ * $ # ?`` or whitespace.
    """
    if not isinstance(value, str):
        raise InvalidIdError(f"{what} must be a str, got {type(value).__name__} {value!r}")
    if not value:
        raise InvalidIdError(f"{what} must not be empty")
    if len(value) > MAX_ID_LEN:
        raise InvalidIdError(
            f"{what} {value[:MAX_ID_LEN]!r}... has {len(value)} characters, limit {MAX_ID_LEN}"
        )
    bad = sorted(set(value) & _FORBIDDEN_ID_CHARS)
    if bad:
        raise InvalidIdError(
            f"{what} {value!r} contains forbidden character(s) {''.join(bad)!r} "
            f"(forbidden: / * $ # ? and whitespace)"
        )
    if _WHITESPACE.search(value):
        raise InvalidIdError(f"{what} {value!r} contains whitespace")
    return value


def id_problem(value: str) -> str:
    """Why ``value`` is not a valid id (the message of :func:`validate_id`), or ``"not an id"``
    where it passes that check but a stricter pattern refused it."""
    try:
        validate_id(value, "id")
    except InvalidIdError as exc:
        return str(exc)
    return "not an id"


def wrap_phase(phase_rad: float) -> float:
    """Wrap an angle to ``[0, 2pi)`` [rad]; never returns 2pi (float rounding is folded to 0)."""
    wrapped = math.fmod(phase_rad, TWO_PI)
    if wrapped < 0.0:
        wrapped += TWO_PI
    if wrapped >= TWO_PI:  # e.g. fmod(-1e-20) + 2pi rounds to 2pi
        wrapped = 0.0
    return wrapped + 0.0  # folds -0.0 to 0.0


MAX_PLAN_LEN: Final = 200
"""Most positions a :attr:`PhaseMsg.plan_s_m` may carry (a 5 s horizon at 0.1 s is 50)."""
MAX_ACTIVE_IDS: Final = 512
"""Most vehicle ids a :attr:`StateMsg.active_ids` may carry (the payload limit binds first for
long ids)."""
