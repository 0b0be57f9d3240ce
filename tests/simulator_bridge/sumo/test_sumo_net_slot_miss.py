"""A phased vehicle whose slot the controller pushes back a wave, close to its box, on the
``--net`` path (issue 22: ``rand-2027``, junction 39, 12.7 s: vehicle 1, pushed back 17 m
before its stop line at 9.3 m/s and +1.5 m/s^2, could not slow down to the later wave with
the tracker's jerk limit, entered the box 3 s before its new slot and hit vehicle 0 on its
own slot). The two crossing straights of the T junction of :mod:`t_junction` (SC -> CN and
WC -> CE, both served by phase); the push-back is forced at the state of the failure.

Needs Eclipse SUMO; fails, not skips, without it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.controller.kuramoto import ControlOutput
from agent.scenario.model import load_scenario
from simulator_bridge.runs.simulate import SlotTally
from simulator_bridge.sumo.net_kuramoto import NetKuramotoControl
from tests.simulator_bridge.sumo.t_junction import t_junction_plant, t_net

pytestmark = pytest.mark.sumo

ROUTES = {"a": ("WC", "CE"), "b": ("SC", "CN")}  # plant ids 0 and 1
A, B = 0, 1


def _push_back_b_at(ctl: NetKuramotoControl, s_m: float) -> dict[str, Any]:
    """Wrap the controller: the first step with b's front past ``s_m`` (before its stop line)
    pushes b's slot back one wave (its phase -2 pi, ``slot_miss``), as the slot check does."""
    step: Callable[..., ControlOutput] = ctl.kur.step
    seen: dict[str, Any] = {"state": None}

    def wrapped(*args: Any, **kw: Any) -> ControlOutput:
        out = step(*args, **kw)
        ids, state = args[0], args[2]
        rows = np.flatnonzero(ids == B)
        if seen["state"] is None and rows.size and s_m <= state[rows[0], 0] < 0.0:
            k = int(rows[0])
            seen["state"] = tuple(float(x) for x in state[k])
            ctl.kur._theta[B] -= 2.0 * math.pi
            miss = np.zeros(ids.size, dtype=bool)
            miss[k] = True
            theta = out.theta_rad.copy()
            theta[k] -= 2.0 * math.pi
            out = dataclasses.replace(out, slot_miss=miss, theta_rad=theta)
        return out

    ctl.kur.step = wrapped  # type: ignore[method-assign]
    return seen


def _drive(tmp_path: Path, push_at_m: float) -> tuple[NetKuramotoControl, dict[str, Any],
                                                       list[tuple[float, int, float]]]:
    """Both vehicles through the junction under NetKuramotoControl (at most 40 s); b's box
    entries as ``(t, movement, s)`` rows while it is in the box, and the first step's
    off-slot and committed sets after the push-back."""
    scenario = load_scenario("paper")
    with t_junction_plant(t_net(tmp_path), scenario, ROUTES) as (_mod, d, plant):
        ctl = NetKuramotoControl(d, scenario, plant, SlotTally())
        seen = _push_back_b_at(ctl, push_at_m)
        in_box: list[tuple[float, int, float]] = []
        for step in range(400):
            obs = plant.observe()
            if not obs.ids.size and step > 0:
                break
            cmd = ctl(obs, step)
            if seen["state"] is not None and "off_slot" not in seen:
                seen["off_slot"] = dict(ctl.off_slot)
                seen["committed"] = dict(getattr(ctl, "committed", {}))
            if seen["state"] is not None and A in ctl.off_slot:
                seen["a_yielded"] = True
            for k in np.flatnonzero(obs.ids == B).tolist():
                sg, m = int(obs.seg[k]), int(obs.move[k])
                if m >= 0 and obs.s_m[k] < -plant.length_m[sg]:
                    in_box.append((obs.t_s, m, float(obs.s_m[k])))
                    seen.setdefault("released_at_entry",
                                    any(v == B for v, _ in ctl.gate.report.wait_s))
                if m >= 0 and B in ctl.off_slot:  # in or past its box, still off its slot
                    seen.setdefault("off_slot_after_entry", []).append(obs.t_s)
            plant.apply(jerk_mps3=cmd.jerk_mps3)
        seen["box"] = {m.index: m.junction for m in d.graph.movements}
    return ctl, seen, in_box


def test_a_vehicle_pushed_back_a_wave_before_its_box_yields_there(tmp_path: Path) -> None:
    """Pushed back 17 m before its stop line (it can still stop at the emergency limits, 6
    m/s^2 and 10 m/s^3, not with the tracker's 3 m/s^3 towards the later wave): b is held
    at its stop line from that very step (off its slot) and enters the box only once the
    yield rule has released it. Before the fix nothing held it: it was in no off-slot list
    and entered the box unreleased."""
    ctl, seen, in_box = _drive(tmp_path, -17.0)
    assert seen["state"] is not None, "b never reached 17 m before its stop line"
    assert B in seen["off_slot"], f"b not off its slot after the push-back at {seen['state']}"
    assert in_box, "b never crossed"
    assert seen["released_at_entry"], "b entered the box without the yield rule's release"
    assert any(v == B for v, _ in ctl.gate.report.wait_s)


def test_a_released_off_slot_vehicle_is_off_its_slot_no_longer_once_in_its_box(
        tmp_path: Path) -> None:
    """Off its slot and released (as above), b is driven through the box by the crossing
    profile; from its first step in the box it is no longer off its slot (its entry is for
    the box it has crossed). Before the fix the entry was cleared only in a step in which
    b was in the box and *not* crossing (a ``continue`` skipped it), so it stayed while b
    crossed and, once b's crossing ended past the box, for the rest of its trip: at later
    boxes it was taken off its slot (by its worst-case bounds) for nothing."""
    ctl, seen, in_box = _drive(tmp_path, -17.0)
    assert B in seen["off_slot"] and in_box and seen["released_at_entry"]
    assert "off_slot_after_entry" not in seen, (
        f"b still off its slot in or past its box at {seen['off_slot_after_entry'][:3]} s")


def test_a_vehicle_pushed_back_too_late_to_stop_is_yielded_to(tmp_path: Path) -> None:
    """Pushed back 2 m before its stop line at about 8 m/s (it cannot stop before its box):
    b is committed to it and is not held; a, the crossing straight on its own slot and still
    able to stop, yields to it at its stop line (off its slot)."""
    ctl, seen, in_box = _drive(tmp_path, -2.0)
    assert seen["state"] is not None
    assert B not in seen["off_slot"]
    assert seen["committed"] == {B: 3}, seen["committed"]
    assert in_box and not seen["released_at_entry"]
    assert seen.get("a_yielded"), seen
    assert ctl.committed == {}  # forgotten once it left the box
