"""The controller's batch for one vehicle (:meth:`agent.onboard.control.AgentRun.finish_step`):
its own row and, with a leader in its state, the leader as a second ("ghost") row, so that the
tracker predicts the leader as the in-process controller does (:func:`control_rows`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agent import wire

__all__ = ["GHOST", "SELF", "ControlRows", "control_rows"]

SELF = 0
"""Controller-local id of the agent's own vehicle."""
GHOST = 1
"""Controller-local id of the leader row (forgotten after every step)."""


@dataclass(frozen=True)
class ControlRows:
    """The arguments of :meth:`agent.controller.kuramoto.KuramotoController.step` for the own
    vehicle (row 0) and its leader's ghost row (row 1, if any)."""

    ids: NDArray[np.int64]
    segments: NDArray[np.int64]
    rows: NDArray[np.float64]
    """(n, 3): s [m], v [m/s], a [m/s^2]."""
    leader: NDArray[np.int64]
    """Each row's leader row (-1: none)."""
    leader_s_m: NDArray[np.float64]
    same_segment: NDArray[np.bool_]
    seeded: bool
    """The ghost row runs with the leader's broadcast phase of this step (on the own segment)."""

    @property
    def n(self) -> int:
        return int(self.ids.size)


def control_rows(
    st: wire.StateMsg, seg: int, n_segments: int, vehicle_length_m: float,
    lp: wire.PhaseMsg | None,
) -> ControlRows:
    """The batch for the state ``st`` on segment ``seg``: the leader's row from the plant's
    leader fields, completed from its phase message ``lp`` (None: a reported or unheard
    leader, planned around from its perceived state alone)."""
    ids = [SELF]
    segs = [seg]
    rows = [(st.s_m, st.speed_mps, st.accel_mps2)]
    leader = [-1]
    leader_s = [math.inf]
    same = [False]
    seeded = False
    if st.leader_id is not None and st.leader_gap_m is not None:
        if st.leader_s_m is not None:
            lead_s = st.leader_s_m
        else:
            lead_s = st.s_m + st.leader_gap_m + vehicle_length_m
        lead_v = st.leader_speed_mps
        if lead_v is None:
            lead_v = lp.speed_mps if lp is not None else st.speed_mps
        lead_a = st.leader_accel_mps2 if st.leader_accel_mps2 is not None else 0.0
        on_seg = (
            st.leader_same_segment if st.leader_same_segment is not None
            else lp is not None and lp.segment_id == st.segment_id
        )
        seeded = bool(
            on_seg and lp is not None and lp.step == st.step
            and lp.phase_unwrapped_rad is not None
        )
        ids.append(GHOST)
        # The ghost row takes part in the controller's spacing reset only with its true
        # phase; the reset against all vehicles ahead is done before.
        segs.append(seg if seeded else (seg + 1) % n_segments)
        rows.append((lead_s, lead_v, lead_a))
        leader[0] = 1
        leader_s[0] = lead_s
        same[0] = bool(on_seg)
        leader.append(-1)
        leader_s.append(math.inf)
        same.append(False)
    return ControlRows(
        np.asarray(ids, dtype=np.int64), np.asarray(segs, dtype=np.int64),
        np.asarray(rows, dtype=np.float64), np.asarray(leader, np.int64),
        np.asarray(leader_s, np.float64), np.asarray(same, dtype=bool), seeded,
    )
