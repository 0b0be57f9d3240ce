"""Export the mean-phase signal schedule as a SUMO static ``tlLogic`` and as a CSV timetable.

Both exports describe the same cycle as :mod:`infrastructure.spat.windows` (same
:func:`~infrastructure.spat.windows.derive_windows`). Pure string building: no SUMO import, no I/O.

Time reference: the caller gives the mean phase ``psi_ref_rad`` at time ``t_ref_s`` (simulation
seconds for SUMO, any clock for the CSV); the schedule assumes ``Psi`` advances at
``omega_n`` from there.

SUMO semantics used: in a static program the phases run in order and repeat; ``offset`` is the
time at which phase 0 starts (modulo the cycle), so phase 0 begins at every
``t = offset + k * cycle``. Signal letters: ``G`` green (protected), ``y`` amber, ``r`` red; one
letter per controlled link, in the link-index order given by the caller.
"""

from __future__ import annotations

import csv
import io
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence

from pydantic import BaseModel, ConfigDict

from agent.wire import spat_model
from infrastructure.spat.windows import (
    GroupWindow,
    IntersectionSignalSpec,
    SpatTimingParams,
    derive_windows,
    state_codes,
    wrap_2pi,
)

SUMO_LETTER_BY_CODE: dict[int, str] = {
    spat_model.STATE_CODE_GREEN: "G",
    spat_model.STATE_CODE_AMBER: "y",
    spat_model.STATE_CODE_RED: "r",
}
_MERGE_EPS_RAD = 1e-9


class CyclePhase(BaseModel):
    """One interval of the cycle during which no signal group changes state."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    start_rad: float
    """Mean phase at the start, relative to the cycle start [rad]."""
    duration_s: float
    codes: dict[int, int]
    """State code (see :data:`agent.wire.spat_model.STATE_BY_CODE`) per signal group id."""


class TimetableRow(BaseModel):
    """One state interval of one signal group [s]."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    t_start_s: float
    t_end_s: float
    signal_group: int
    state: spat_model.MovementPhaseState


def _cycle_start_rad(windows: Sequence[GroupWindow]) -> float:
    """Cycle starts at the green onset of the first switching group (0 if none switches)."""
    for w in windows:
        if not w.always_green:
            return w.green_start_rad
    return 0.0


def cycle_phases(
    spec: IntersectionSignalSpec, timing: SpatTimingParams
) -> tuple[float, list[CyclePhase]]:
    """``(cycle_start_rad, phases)``: the cycle cut at every switch of any group.

    ``cycle_start_rad`` is the (wrapped) mean phase at which phase 0 begins."""
    windows = derive_windows(spec, timing)
    c0 = _cycle_start_rad(windows)
    cuts = {0.0}
    for w in windows:
        if w.always_green:
            continue
        for b in (w.green_start_rad, w.amber_start_rad, w.red_start_rad):
            cuts.add(float(wrap_2pi(b - c0)))
    ordered = sorted(cuts)
    merged = [ordered[0]]
    for c in ordered[1:]:
        if c - merged[-1] > _MERGE_EPS_RAD and spat_model.TWO_PI - c > _MERGE_EPS_RAD:
            merged.append(c)
    ends = [*merged[1:], spat_model.TWO_PI]
    phases = []
    for a, b in zip(merged, ends, strict=True):
        mid = c0 + 0.5 * (a + b)
        phases.append(
            CyclePhase(
                start_rad=a,
                duration_s=(b - a) / timing.omega_rad_s,
                codes={w.signal_group_id: int(state_codes(w, mid)) for w in windows},
            )
        )
    return c0, phases


def _time_of_phase(
    psi_target_rad: float, psi_ref_rad: float, t_ref_s: float, omega: float
) -> float:
    """First time ``>= t_ref_s`` at which the mean phase reaches ``psi_target_rad`` (mod 2 pi)."""
    return t_ref_s + float(wrap_2pi(psi_target_rad - psi_ref_rad)) / omega


def tl_logic_xml(
    spec: IntersectionSignalSpec,
    timing: SpatTimingParams,
    link_signal_groups: Sequence[int],
    *,
    psi_ref_rad: float = 0.0,
    t_ref_s: float = 0.0,
    tls_id: str | None = None,
    program_id: str = "kuramoto",
    decimals: int = 6,
) -> str:
    """SUMO ``<tlLogic type="static">`` element for one intersection.

    ``link_signal_groups[i]`` is the signal group controlling SUMO link index ``i``.
    Durations are rounded to ``decimals`` digits such that they sum to the rounded cycle."""
    known = {g.signal_group_id for g in spec.signal_groups}
    unknown = [g for g in link_signal_groups if g not in known]
    if unknown or not link_signal_groups:
        raise ValueError(
            f"{spec.intersection_id}: link_signal_groups {list(link_signal_groups)} must be "
            f"non-empty and use only signal groups {sorted(known)} (unknown: {unknown})"
        )
    c0, phases = cycle_phases(spec, timing)
    cycle = timing.cycle_s
    t0 = _time_of_phase(c0, psi_ref_rad, t_ref_s, timing.omega_rad_s)
    offset = round(math.fmod(t0, cycle) % cycle, decimals)
    if offset >= round(cycle, decimals):
        offset = 0.0
    root = ET.Element(
        "tlLogic",
        {
            "id": tls_id or spec.intersection_id,
            "type": "static",
            "programID": program_id,
            "offset": _fmt(offset, decimals),
        },
    )
    cum = 0.0
    prev = 0.0
    for ph in phases:
        cum += ph.duration_s
        edge = round(cum, decimals)
        state = "".join(SUMO_LETTER_BY_CODE[ph.codes[g]] for g in link_signal_groups)
        ET.SubElement(root, "phase", {"duration": _fmt(edge - prev, decimals), "state": state})
        prev = edge
    return ET.tostring(root, encoding="unicode")


def _fmt(x: float, decimals: int) -> str:
    text = f"{x:.{decimals}f}".rstrip("0").rstrip(".")
    return text if text not in ("", "-0") else "0"


def timetable_rows(
    spec: IntersectionSignalSpec,
    timing: SpatTimingParams,
    *,
    psi_ref_rad: float,
    t_ref_s: float,
    n_cycles: int = 1,
) -> list[TimetableRow]:
    """Per group, consecutive state intervals tiling ``[t_ref_s, t_ref_s + n_cycles * T)``."""
    if n_cycles < 1:
        raise ValueError(f"n_cycles={n_cycles} must be >= 1")
    c0, phases = cycle_phases(spec, timing)
    omega = timing.omega_rad_s
    t_end = t_ref_s + n_cycles * timing.cycle_s
    # Cycle k of the program starts at t0 + k T; start one cycle early to cover t_ref_s.
    t0 = _time_of_phase(c0, psi_ref_rad, t_ref_s, omega) - timing.cycle_s
    rows: list[TimetableRow] = []
    for g in spec.signal_groups:
        gid = g.signal_group_id
        current: tuple[int, float] | None = None  # (code, start)
        k = 0
        while True:
            base = t0 + k * timing.cycle_s
            if base >= t_end:
                break
            for ph in phases:
                a = max(base + ph.start_rad / omega, t_ref_s)
                b = min(base + ph.start_rad / omega + ph.duration_s, t_end)
                if b <= a:
                    continue
                code = ph.codes[gid]
                if current is None:
                    current = (code, a)
                elif current[0] != code:
                    rows.append(_row(gid, current, a))
                    current = (code, a)
            k += 1
        if current is not None:
            rows.append(_row(gid, current, t_end))
    rows.sort(key=lambda r: (r.t_start_s, r.signal_group))
    return rows


def _row(gid: int, current: tuple[int, float], end: float) -> TimetableRow:
    return TimetableRow(
        t_start_s=current[1],
        t_end_s=end,
        signal_group=gid,
        state=spat_model.STATE_BY_CODE[current[0]],
    )


def timetable_csv(
    spec: IntersectionSignalSpec, timing: SpatTimingParams, *, psi_ref_rad: float,
    t_ref_s: float, n_cycles: int = 1, decimals: int = 6,
) -> str:
    """CSV ``t_start_s,t_end_s,signal_group,state`` of :func:`timetable_rows`.

    ``state`` is the MovementPhaseState value; consecutive rows of a group share their
    boundary text exactly, so a parser sees no gaps."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["t_start_s", "t_end_s", "signal_group", "state"])
    for row in timetable_rows(
        spec, timing, psi_ref_rad=psi_ref_rad, t_ref_s=t_ref_s, n_cycles=n_cycles
    ):
        writer.writerow(
            [
                f"{row.t_start_s:.{decimals}f}",
                f"{row.t_end_s:.{decimals}f}",
                row.signal_group,
                row.state.value,
            ]
        )
    return buf.getvalue()
