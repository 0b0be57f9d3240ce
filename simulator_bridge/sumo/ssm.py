"""SUMO's surrogate safety measures device (SSM): the independent check of our safety monitor on
SUMO runs. Every vehicle carries the device; it logs each encounter whose time to collision
(TTC) falls below ``TTC_THRESHOLD_S`` or whose post-encroachment time (PET) falls below
``PET_THRESHOLD_S`` (SUMO's defaults, 3 s and 2 s), from SUMO's own geometry and the junctions'
foe matrices. :func:`read_ssm` reduces the device's file to the minimum and low quantile of
both measures and the count of conflicts with PET under 1 s (the serious-conflict limit the
traffic-conflict literature uses; our monitor reports PET beside it).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

TTC_THRESHOLD_S = 3.0
PET_THRESHOLD_S = 2.0
SERIOUS_PET_S = 1.0


def ssm_options(path: Path) -> list[str]:
    """SUMO command-line options that equip every vehicle with the SSM device writing ``path``."""
    return [
        "--device.ssm.probability", "1",
        "--device.ssm.measures", "TTC PET",
        "--device.ssm.thresholds", f"{TTC_THRESHOLD_S:g} {PET_THRESHOLD_S:g}",
        "--device.ssm.trajectories", "false",
        "--device.ssm.file", str(path),
    ]


def _value(el: ET.Element | None) -> float | None:
    if el is None:
        return None
    try:
        val = float(el.attrib.get("value", "NA"))
    except ValueError:
        return None
    return val if math.isfinite(val) else None


def read_ssm(path: Path) -> dict[str, object]:
    """Summary of an SSM output file: conflicts logged, TTC and PET minimum and 1 % quantile
    [s], and conflicts with PET below ``SERIOUS_PET_S``. A conflict logged by both vehicles
    counts once per ordered pair, as SUMO writes it. A missing file gives ``{"missing": path}``.
    """
    if not path.is_file():
        return {"missing": str(path)}
    ttc: list[float] = []
    pet: list[float] = []
    n = 0
    for _event, el in ET.iterparse(path, events=("end",)):
        if el.tag != "conflict":
            continue
        n += 1
        t = _value(el.find("minTTC"))
        p = _value(el.find("PET"))
        if t is not None:
            ttc.append(t)
        if p is not None:
            pet.append(p)
        el.clear()

    def stat(xs: list[float], q: float | None = None) -> float | None:
        if not xs:
            return None
        return round(float(np.quantile(xs, q) if q is not None else min(xs)), 3)

    return {
        "conflicts_logged": n,
        "ttc_s_min": stat(ttc),
        "ttc_s_p01": stat(ttc, 0.01),
        "pet_s_min": stat(pet),
        "pet_s_p01": stat(pet, 0.01),
        "pet_below_1s": sum(1 for p in pet if p < SERIOUS_PET_S),
        "thresholds_s": {"ttc": TTC_THRESHOLD_S, "pet": PET_THRESHOLD_S},
    }


__all__ = ["PET_THRESHOLD_S", "SERIOUS_PET_S", "TTC_THRESHOLD_S", "read_ssm", "ssm_options"]
