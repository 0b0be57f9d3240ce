"""The onboard agent's settings as a strict msgspec Struct (:class:`AgentSettings`), the form
the agent's control step and loop run on.

:class:`agent.runtime.process_config.AgentConfig` (pydantic) stays the one declaration of the
agent's settings: the flags, ``KV2X_*`` variables, file keys and ``kv2x up``'s command lines
come from it, and it validates them. :class:`AgentSettings` is its twin for the agent process:
the same fields, defaults, bounds and checks (tested field by field, and on the same good and
bad documents, in ``tests/agent/runtime/test_agent_settings.py``), built from a validated
config (:func:`agent_settings`) or decoded from its JSON (:func:`decode_agent_settings`)
without pydantic. This module imports msgspec, the standard library and pydantic-free helpers
only, so that an agent process that holds only these settings need not import pydantic
(pydantic and its first model cost an agent about 14 MB resident: ``python
bench/agent_memory.py --floor``).

Strictness: unknown fields are refused, numbers must be finite and within their bounds, ids
match ``[A-Za-z0-9_.-]{1,64}``, endpoints are checked as ``AgentConfig`` checks them; a text
field must be a JSON string (AgentConfig's ``strict=False`` text fields also take a number from
a file, ``vehicle = 7``; a validated config's JSON always has the string). A refusal is a
:class:`SettingsError` naming the field, the value and the limit.
"""

from __future__ import annotations

import math
import re
import threading
from pathlib import PurePath
from typing import TYPE_CHECKING, Annotated, Any, Final, Literal

import msgspec

from agent.runtime.endpoints import validate_endpoint
from agent.runtime.zenoh_runtime import (
    AGENT_BATCH_BYTES,
    AGENT_ZENOH_RUNTIME,
    MAX_BATCH_BYTES,
    MIN_BATCH_BYTES,
    check_zenoh_runtime,
)
from agent.scenario.json_object import decode_json_object

__all__ = ["AgentDerived", "AgentSettings", "SettingsError", "agent_settings",
           "decode_agent_settings"]

ID_PATTERN: Final = r"^[A-Za-z0-9_.-]{1,64}$"
"""What every id setting matches (as :mod:`agent.runtime.process_config` checks it)."""

_Id = Annotated[str, msgspec.Meta(pattern=ID_PATTERN)]
_NonNegative = Annotated[float, msgspec.Meta(ge=0.0)]
_Positive = Annotated[float, msgspec.Meta(gt=0.0)]


class AgentDerived:
    """What the agent's settings derive from their fields, shared by ``AgentConfig`` and
    :class:`AgentSettings` (one implementation)."""

    __slots__ = ()
    if TYPE_CHECKING:  # the fields it reads (declared by the classes; none of its own)
        fault: str
        fault_vehicles: tuple[str, ...]
        vehicle: str
        barrier_ms: float

    @property
    def lies(self) -> bool:
        """This agent injects its ``fault``."""
        return self.fault != "none" and (not self.fault_vehicles
                                         or self.vehicle in self.fault_vehicles)

    @property
    def barrier_timeout_s(self) -> float:
        """``barrier_ms`` in seconds (0: no barrier)."""
        return self.barrier_ms / 1000.0


class SettingsError(ValueError):
    """A settings document is refused; ``setting`` names the field (``""``: the document)."""

    def __init__(self, setting: str, message: str) -> None:
        self.setting = setting
        super().__init__(f"setting {setting!r}: {message}" if setting else message)


class AgentSettings(msgspec.Struct, AgentDerived, frozen=True, forbid_unknown_fields=True,
                    kw_only=True):
    """``kv2x agent``'s settings (the fields of ``AgentConfig``; see there for each one's
    meaning and unit), in its order. Paths are strings, normalised as ``pathlib`` does
    (``""`` is ``"."``); integers are 64-bit (msgspec's)."""

    zenoh_config: str | None = None
    connect: tuple[str, ...] = ()
    network: _Id = "kv2x"
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "WARNING"
    scenario: str = "paper"
    vehicle: _Id
    latency_ms: _NonNegative = 0.0
    loss: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.0
    seed: int = 0
    barrier_ms: _NonNegative = 300.0
    topology: str = "all"
    aggregator_id: _Id = "rsu"
    report: str | None = None
    peer_timeout_s: _Positive = 0.35
    idle_timeout_s: _Positive = 0.25
    plant_grace_s: _NonNegative = 3.0
    aggregator_wait_s: _NonNegative = 30.0
    design_timeout_s: _Positive = 10.0
    roadside_id: _Id = "plant"
    controller: Literal["kuramoto", "kuramoto-slots"] = "kuramoto"
    fault: Literal["none", "frozen_phase", "phase_plus_pi"] = "none"
    fault_vehicles: tuple[_Id, ...] = ()
    fault_start_s: Annotated[float, msgspec.Meta(ge=0.0, le=1.0e6)] = 0.0
    zenoh_runtime: str = AGENT_ZENOH_RUNTIME
    zenoh_batch_bytes: Annotated[int, msgspec.Meta(ge=MIN_BATCH_BYTES, le=MAX_BATCH_BYTES)] = (
        AGENT_BATCH_BYTES)

    def __post_init__(self) -> None:
        """The checks a field type cannot state: finite numbers, endpoints, and a router to
        connect to (``connect`` or a zenoh config file with its own endpoints). Constructed in
        code (not decoded), the fields' types and bounds are checked too, as a decode does."""
        if not getattr(_DECODING, "on", False):
            _convert(msgspec.structs.asdict(self))
            return
        for name in ("zenoh_config", "report"):  # spelt as AgentConfig's Path spells them
            path = getattr(self, name)
            if path is not None and str(PurePath(path)) != path:
                msgspec.structs.force_setattr(self, name, str(PurePath(path)))
        for name in self.__struct_fields__:
            value = getattr(self, name)
            if isinstance(value, float) and not math.isfinite(value):
                raise SettingsError(name, f"{value!r} is not a finite number")
        if not self.connect and self.zenoh_config is None:
            raise SettingsError("connect", "give connect endpoints or a zenoh_config file "
                                "with connect endpoints, or both")
        for endpoint in self.connect:
            try:
                validate_endpoint(endpoint)
            except ValueError as exc:
                raise SettingsError("connect", str(exc)) from None
        try:
            check_zenoh_runtime(self.zenoh_runtime)
        except ValueError as exc:
            raise SettingsError("zenoh_runtime", str(exc)) from None


_DECODING = threading.local()
"""``on`` while this thread converts a document (then ``__post_init__`` checks only what the
field types cannot)."""

_PATH = re.compile(r"`\$\.(\w+)")
_UNKNOWN = re.compile(r"unknown field `(\w+)`")


def _refusal(exc: msgspec.ValidationError, doc: Any) -> SettingsError:
    """The :class:`SettingsError` of a msgspec refusal of ``doc``: the field from the error's
    path, its value from ``doc``, the limit from msgspec's message."""
    if isinstance(exc.__cause__, SettingsError):  # raised by __post_init__
        return exc.__cause__
    text = str(exc)
    unknown = _UNKNOWN.search(text)
    if unknown is not None:
        return SettingsError(unknown.group(1), "unknown setting (no field of AgentSettings)")
    m = _PATH.search(text)
    if m is None:
        return SettingsError("", text)
    field = m.group(1)
    detail = text.split(" - at ", 1)[0]
    if isinstance(doc, dict) and field in doc:
        return SettingsError(field, f"{doc[field]!r} refused: {detail}")
    return SettingsError(field, detail)


def agent_settings(cfg: Any) -> AgentSettings:
    """The settings of ``cfg``: an :class:`AgentSettings` as it is, a validated
    ``AgentConfig`` (any object with pydantic's ``model_dump``) converted through its JSON
    form, or that JSON form (a dict); :class:`SettingsError` if that form is refused."""
    if isinstance(cfg, AgentSettings):
        return cfg
    if isinstance(cfg, dict):  # the JSON form itself (e.g. from a resolved payload)
        return _convert(cfg)
    return _convert(cfg.model_dump(mode="json"))


def _convert(doc: Any) -> AgentSettings:
    """``doc`` (a mapping of JSON values) as :class:`AgentSettings`; SettingsError."""
    _DECODING.on = True
    try:
        return msgspec.convert(doc, AgentSettings, strict=True)
    except msgspec.ValidationError as exc:
        raise _refusal(exc, doc) from None
    finally:
        _DECODING.on = False


def decode_agent_settings(data: bytes | str) -> AgentSettings:
    """Decode a JSON object of settings (e.g. ``AgentConfig.model_dump_json()``);
    :class:`SettingsError` naming the field, the value and the limit of the first fault."""
    return _convert(decode_json_object(data, SettingsError, "a JSON object of settings"))
