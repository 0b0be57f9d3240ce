"""Hypothesis strategies for valid wire messages of every kind, over their whole ranges.

Shared by the round-trip tests (``test_codec_roundtrip.py``), the old/new codec comparison
(``test_codec_oracle.py``) and nothing else. Each strategy draws the keyword arguments of a
message that satisfies its cross-field rules; ``messages()`` builds any of them.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

from hypothesis import strategies as st

from agent import wire
from agent.design.network_design import design
from agent.scenario.model import PAPER, scenario_json, scenario_sha256
from agent.wire.spat_model import SpatMessage
from infrastructure.spat.build import build_spat, failsafe_spat
from infrastructure.spat.plan import SpatNodeConfig, signal_specs, timing_params

MAX_I64 = 2**63 - 1
id_chars = st.characters(
    codec="utf-8", exclude_categories=("Cs", "Zs", "Zl", "Zp", "Cc"), exclude_characters="/*$#?"
)
ids = st.text(alphabet=id_chars, min_size=1, max_size=wire.MAX_ID_LEN).filter(
    lambda s: not any(c.isspace() for c in s)
)
i64 = st.integers(0, MAX_I64)


def bounded(limit: float, lo: float | None = None) -> st.SearchStrategy[float]:
    """Finite floats in ``[lo, limit]`` (``lo = -limit`` by default), bounds and -0.0 included."""
    low = -limit if lo is None else lo
    return st.floats(low, limit, allow_nan=False, allow_infinity=False)


def header(draw: st.DrawFn, sender: str | None = None) -> dict[str, Any]:
    return dict(
        sender_id=sender if sender is not None else draw(ids),
        epoch=draw(i64), seq=draw(i64), stamp_ns=draw(i64),
    )


def opt(draw: st.DrawFn, strategy: st.SearchStrategy[Any]) -> Any:
    return draw(st.one_of(st.none(), strategy))


@st.composite
def phase_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    vid = draw(ids)
    unwrapped = opt(draw, bounded(1e6))
    phase = wire.wrap_phase(unwrapped) if unwrapped is not None else draw(bounded(1e6))
    xy = draw(st.booleans())
    return dict(
        header(draw, vid), vehicle_id=vid, intersection_id=draw(ids), segment_id=draw(ids),
        phase_rad=phase, phase_unwrapped_rad=unwrapped, omega_rad_s=draw(bounded(100.0)),
        speed_mps=draw(bounded(100.0, 0.0)), s_m=draw(bounded(1e5)), step=opt(draw, i64),
        plan_s_m=opt(draw, st.lists(bounded(1e5), max_size=wire.MAX_PLAN_LEN).map(tuple)),
        x_m=draw(bounded(1e5)) if xy else None, y_m=draw(bounded(1e5)) if xy else None,
        wall_ns=opt(draw, i64),
    )  # fmt: skip


@st.composite
def state_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    vid = draw(ids)
    leader = opt(draw, ids.filter(lambda x: x != vid))
    led = leader is not None
    xy = draw(st.booleans())
    entered_net = draw(st.booleans())
    seg = draw(ids)
    return dict(
        header(draw), vehicle_id=vid, step=draw(i64), t_s=draw(bounded(1e9, 0.0)),
        segment_id=seg, s_m=draw(bounded(1e5)), speed_mps=draw(bounded(100.0, 0.0)),
        accel_mps2=draw(bounded(30.0)), leader_id=leader,
        leader_gap_m=draw(bounded(1e5, 0.0)) if led else None,
        leader_speed_mps=opt(draw, bounded(100.0, 0.0)) if led else None,
        entered_network=entered_net, entered_segment=entered_net or draw(st.booleans()),
        left_network=draw(st.booleans()),
        leader_s_m=opt(draw, bounded(1e5)) if led else None,
        leader_accel_mps2=opt(draw, bounded(30.0)) if led else None,
        leader_same_segment=opt(draw, st.booleans()) if led else None,
        x_m=draw(bounded(1e5)) if xy else None, y_m=draw(bounded(1e5)) if xy else None,
        next_segment_id=opt(draw, ids), from_segment_id=opt(draw, ids.filter(lambda x: x != seg)),
        active_ids=opt(draw, st.lists(ids, max_size=20).map(tuple)),
    )  # fmt: skip


@st.composite
def cmd_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    vid = draw(ids)
    return dict(
        header(draw, vid), vehicle_id=vid, step=draw(i64), jerk_mps3=draw(bounded(100.0)),
        tracker=draw(st.sampled_from(wire.TrackerPath)), phase_next_rad=opt(draw, bounded(1e6)),
    )


@st.composite
def aggregate_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.integers(0, 1_000_000))
    angle = draw(bounded(math.pi))
    norm = 0.0 if n == 0 else draw(st.floats(0.0, 1.0)) * n
    start = draw(i64)
    return dict(
        header(draw), intersection_id=draw(ids), r=0.0 if n == 0 else draw(st.floats(0.0, 1.0)),
        psi_rad=draw(bounded(1e6)), n_vehicles=n, window_start_ns=start,
        window_end_ns=draw(st.integers(start, MAX_I64)), sum_cos=norm * math.cos(angle),
        sum_sin=norm * math.sin(angle), step=opt(draw, i64), complete=draw(st.booleans()),
        wall_ns=opt(draw, i64),
    )  # fmt: skip


@cache
def _spat_setup() -> tuple[Any, Any]:
    dsg = design(PAPER)
    return signal_specs(dsg), timing_params(dsg, PAPER, SpatNodeConfig())


@st.composite
def spat_messages(draw: st.DrawFn) -> tuple[str, SpatMessage]:
    specs, timing = _spat_setup()
    spec = draw(st.sampled_from(specs))
    now = draw(st.floats(1.6e9, 1.9e9))
    revision = draw(st.integers(0, 127))
    if draw(st.booleans()):
        return spec.intersection_id, failsafe_spat([spec], now, revision)
    r = draw(st.floats(0.0, 1.0))
    return spec.intersection_id, build_spat(
        [spec], timing, draw(bounded(1e3)), r, now, revision
    )


@st.composite
def spat_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    iid, spat = draw(spat_messages())
    return dict(
        header(draw), intersection_id=iid, failsafe=draw(st.booleans()),
        coherence_r=draw(st.floats(0.0, 1.0)), mean_phase_rad=draw(bounded(1e6)),
        n_phases=draw(st.integers(0, 1_000_000)), spat=spat,
    )  # fmt: skip


@st.composite
def proxy_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    step = draw(i64)
    return dict(
        header(draw), vehicle_id=draw(ids), step=step, t_s=draw(bounded(1e9, 0.0)),
        segment_id=draw(ids), s_m=draw(bounded(1e5)), speed_mps=draw(bounded(100.0, 0.0)),
        accel_mps2=draw(bounded(30.0)), from_segment_id=opt(draw, ids),
        next_segment_id=opt(draw, ids), reason=draw(st.sampled_from(wire.ProxyReason)),
        orphaned_step=draw(st.integers(0, step)),
    )  # fmt: skip


@st.composite
def misbehaviour_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    step = draw(i64)
    flagged = draw(st.booleans())
    reasons = (
        tuple(draw(st.lists(st.sampled_from(["position", "rate"]), min_size=1, max_size=2)))
        if flagged else ()
    )
    return dict(
        header(draw), vehicle_id=draw(ids), flagged=flagged, step=step,
        t_s=draw(bounded(1e9, 0.0)), since_step=draw(st.integers(0, step)), reasons=reasons,
    )  # fmt: skip


@cache
def _design_setup() -> tuple[str, str]:
    return scenario_sha256(PAPER), scenario_json(PAPER)


@st.composite
def design_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    sha, text = _design_setup()
    return dict(
        header(draw), scenario_sha256=sha, scenario_name=draw(st.text(min_size=1, max_size=100)),
        scenario_json=draw(st.sampled_from([text, "{}", '{"a":1}'])),
        vehicles=draw(st.integers(1, 1_000_000)), drain_s=draw(bounded(86_400.0, 0.0)),
    )  # fmt: skip


KWARGS: dict[str, st.SearchStrategy[dict[str, Any]]] = {
    "PhaseMsg": phase_kwargs(),
    "StateMsg": state_kwargs(),
    "CmdMsg": cmd_kwargs(),
    "AggregateMsg": aggregate_kwargs(),
    "SpatWireMsg": spat_kwargs(),
    "ProxyMsg": proxy_kwargs(),
    "MisbehaviourReport": misbehaviour_kwargs(),
    "DesignMsg": design_kwargs(),
}
"""Keyword arguments of a valid message, by the name of its ``wire`` class."""

HOT_PATH = ("PhaseMsg", "StateMsg", "CmdMsg", "AggregateMsg", "SpatWireMsg")


def messages(name: str) -> st.SearchStrategy[wire.Message]:
    """Valid messages of the ``wire`` class ``name``."""
    model = getattr(wire, name)
    return KWARGS[name].map(lambda kw: model(**kw))
