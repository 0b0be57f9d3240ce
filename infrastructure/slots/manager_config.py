"""``kv2x slots``'s settings: one frozen, strict model (:class:`SlotsConfig`, file table
``[slots]``), resolved like every process's (flags, ``KV2X_*`` variables, a file; see
:mod:`agent.runtime.process_config`)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator

from agent.runtime.process_config import PROCESS_MODELS, Cli, LogLevel, ProcessConfig
from agent.wire.slot_msgs import MAX_INDEX

__all__ = ["SlotsConfig"]

_PAIR = re.compile(r"^(\d{1,7}):(\d{1,7})$")


def _index(text: str, what: str) -> int:
    if not text.isdigit() or int(text) > MAX_INDEX:
        raise ValueError(f"{what} {text!r} must be an integer in [0, {MAX_INDEX}]")
    return int(text)


class SlotsConfig(ProcessConfig):
    """``kv2x slots`` (a roadside slot manager; file table ``[slots]``)."""

    log_level: LogLevel = "INFO"
    node_id: Annotated[str, Cli(flags=("--id", "--node-id"))] = Field("slots", strict=False)
    """Manager id: the ``<manager>`` chunk of the slot keys and the sender of its answers."""
    nodes: Annotated[tuple[str, ...], Cli(metavar="NODE")] = Field(strict=False)
    """Node indices this manager owns (a box, or a region: repeat the flag, or comma-separate
    in KV2X_NODES); requests for any other node are refused."""
    conflicts: Annotated[tuple[str, ...], Cli(metavar="A:B")] = Field((), strict=False)
    """Pairs of conflicting movement indices, ``A:B`` (repeatable)."""
    conflict_sep_slots: int = Field(1, ge=1, le=1000)
    """Least slot distance of two grants of conflicting movements at one node [slots]."""
    headway_sep_slots: int = Field(1, ge=1, le=1000)
    """Least slot distance of two vehicles of one lane at either end of it [slots]."""
    grant_ttl_s: float = Field(2.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    """A grant not confirmed within this time is dropped and its slots freed [s]."""
    max_hold_s: float = Field(600.0, gt=0.0, le=86_400.0, allow_inf_nan=False)
    """A confirmed grant held longer is revoked (``held_too_long``) [s]."""
    max_request_age_s: float = Field(5.0, ge=0.0, le=3600.0, allow_inf_nan=False)
    """Requests stamped earlier than this before the manager clock are refused [s]."""
    max_skew_s: float = Field(1.0, ge=0.0, le=3600.0, allow_inf_nan=False)
    """Requests stamped later than this after the manager clock are refused [s]."""
    max_vehicles: int = Field(10_000, ge=1, le=1_000_000)
    """Most vehicles holding a grant at once (then ``overloaded``)."""
    max_checks: int = Field(20_000, ge=1, le=10_000_000)
    """Bound of the scheduler's search per request (then ``search_cut``)."""
    clock: Literal["wall", "sim"] = "wall"
    """wall: Unix time (agents on the same clock); sim: the plant's simulation time, followed
    from its states on kv2x/<net>/state/* (lockstep runs)."""
    idle_timeout_s: float = Field(0.05, gt=0.0, le=10.0, allow_inf_nan=False)
    """Wake-up period while nothing arrives (expiries, presence, stop) [s]."""
    revoke_on_agent_loss: bool = True
    """Revoke a vehicle's grant when its agent's liveliness token (alive/agent/<vehicle>),
    once seen, disappears."""
    report: Annotated[Path | None, Cli(metavar="FILE.json")] = Field(None, strict=False)
    """Write the counters here on exit."""

    @field_validator("nodes")
    @classmethod
    def _nodes(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if not v:
            raise ValueError("give at least one node index (--nodes NODE, repeatable)")
        seen = [_index(x, "node") for x in v]
        if len(set(seen)) != len(seen):
            raise ValueError(f"node indices {list(v)} repeat one")
        return v

    @field_validator("conflicts")
    @classmethod
    def _conflicts(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        for pair in v:
            m = _PAIR.match(pair)
            if m is None or int(m[1]) == int(m[2]):
                raise ValueError(f"conflict {pair!r} must be A:B with two different movement "
                                 "indices")
            _index(m[1], "movement"), _index(m[2], "movement")
        return v

    @property
    def node_indices(self) -> tuple[int, ...]:
        """:attr:`nodes` as integers."""
        return tuple(int(x) for x in self.nodes)

    @property
    def conflict_pairs(self) -> tuple[tuple[int, int], ...]:
        """:attr:`conflicts` as integer pairs."""
        return tuple((int(a), int(b)) for a, b in (p.split(":") for p in self.conflicts))


PROCESS_MODELS["slots"] = SlotsConfig
