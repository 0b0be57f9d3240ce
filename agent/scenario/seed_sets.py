"""The three disjoint sets of demand seeds: development, calibration and evaluation.

* **development** (0-99): every seed used while the method and its settings were built and
  debugged (the tests, the runs quoted in docstrings, the choice of ``paper-safe``'s operating
  rules on seeds 1-5). Numbers on these seeds are not a result.
* **calibration** (1000 and up): seeds on which settings may be tuned: the fixed-time baseline's
  offset search runs on ``baseline.calibration_seed`` (default 1,000,003).
* **evaluation** (101-120): held out; nothing is tuned or chosen on them. The headline comes from
  these 20 seeds (``kv2x simulate --seed-set evaluation``).

Seeds outside all three (100, 121-999) are *unassigned*. Pure data and lookups, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SeedSet:
    """A named set of seeds ``first .. last`` (inclusive; ``last = None``: no upper end)."""

    name: str
    first: int
    last: int | None
    purpose: str

    def __contains__(self, seed: object) -> bool:
        """Whether ``seed`` (an int) is in the set."""
        if not isinstance(seed, int) or isinstance(seed, bool):
            return False
        return seed >= self.first and (self.last is None or seed <= self.last)

    @property
    def label(self) -> str:
        """``"101-120"`` or ``"1000 and up"``."""
        return f"{self.first}-{self.last}" if self.last is not None else f"{self.first} and up"

    def take(self, n: int | None = None) -> list[int]:
        """The first ``n`` seeds of the set (all of a bounded set when ``n`` is None)."""
        if n is None:
            if self.last is None:
                raise ValueError(f"seed set {self.name!r} has no upper end: give a count")
            n = self.last - self.first + 1
        if n < 1:
            raise ValueError(f"seed count must be >= 1, got {n}")
        size = None if self.last is None else self.last - self.first + 1
        if size is not None and n > size:
            raise ValueError(f"seed set {self.name!r} ({self.label}) has {size} seeds, asked {n}")
        return list(range(self.first, self.first + n))


DEVELOPMENT = SeedSet("development", 0, 99, "building, debugging and choosing settings")
CALIBRATION = SeedSet("calibration", 1000, None, "tuning settings (the baseline's offsets)")
EVALUATION = SeedSet("evaluation", 101, 120, "held out: the reported results")

#: The sets by name, in the order development, calibration, evaluation.
SEED_SETS: dict[str, SeedSet] = {s.name: s for s in (DEVELOPMENT, CALIBRATION, EVALUATION)}

__all__ = [
    "CALIBRATION",
    "DEVELOPMENT",
    "EVALUATION",
    "SEED_SETS",
    "SeedSet",
    "seed_set_of",
    "seed_sets_block",
]


def seed_set_of(seeds: list[int]) -> str:
    """The name of the set holding every seed of ``seeds``; ``"mixed"`` if they span sets,
    ``"unassigned"`` if some seed is in none."""
    names = set()
    for s in seeds:
        hit = [n for n, st in SEED_SETS.items() if s in st]
        if not hit:
            return "unassigned"
        names.add(hit[0])
    if len(names) == 1:
        return names.pop()
    return "mixed"


def seed_sets_block(seeds: list[int], calibration_seed: int | None = None) -> dict[str, object]:
    """``summary['seed_sets']``: the three sets, the seeds of this run and the set they are in
    (and the baseline's calibration seed with its set, when given)."""
    out: dict[str, object] = {
        "sets": {n: {"seeds": s.label, "purpose": s.purpose} for n, s in SEED_SETS.items()},
        "seeds": list(seeds),
        "set": seed_set_of(list(seeds)),
    }
    if calibration_seed is not None:
        out["baseline_calibration_seed"] = calibration_seed
        out["baseline_calibration_seed_set"] = seed_set_of([calibration_seed])
    return out
