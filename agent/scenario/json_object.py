"""The strict start of every settings decode without pydantic: JSON text to one JSON object.

Shared by the scenario twins (:func:`agent.scenario.lean_base.decode_lean`) and the onboard
agent's settings (:func:`agent.runtime.agent_settings.decode_agent_settings`). Imports msgspec
and the standard library only.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgspec

__all__ = ["decode_json_object"]


def decode_json_object(data: bytes | str, refusal: Callable[[str, str], Exception],
                       expected: str = "a JSON object") -> dict[str, Any]:
    """``data`` decoded as a JSON object; anything else raises ``refusal("", message)`` (the
    caller's error type, its field ``""``: the document), the message saying ``not JSON`` or
    ``expected <expected>, got <type>``."""
    try:
        doc = msgspec.json.decode(data)
    except msgspec.DecodeError as exc:
        raise refusal("", f"not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise refusal("", f"expected {expected}, got {type(doc).__name__}")
    return doc
