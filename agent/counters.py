"""Counters of a run as JSON: the one ``as_dict`` of the plain counter dataclasses (the box
gate's, the yield gate's, the slot scheduler's, the reservation manager's)."""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass
class Counters:
    """Base of a dataclass whose fields are all counts: :meth:`as_dict` reports every field in
    declaration order, an ``int`` as it is and a set (of vehicles, say) by its size."""

    def as_dict(self) -> dict[str, int]:
        """JSON-ready counters, one key per field."""
        out: dict[str, int] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = len(value) if isinstance(value, (set, frozenset)) else value
        return out


__all__ = ["Counters"]
