"""What a controller sees of a plant (:class:`Observation`) and what every plant offers
(:class:`Plant`): the bundled grid, the Zenoh plant node and the SUMO bridges satisfy it."""

from __future__ import annotations

from typing import Protocol

import msgspec
import numpy as np
from numpy.typing import NDArray

from agent.arrays import FloatArray, IntArray


class Observation(msgspec.Struct, frozen=True):
    """What a controller sees of the active vehicles at one step (arrays of equal length).

    A frozen msgspec ``Struct``, not a frozen dataclass: every plant builds one per step, and
    its 13 fields cost a frozen dataclass ~3.5 us (``object.__setattr__`` per field) against
    ~0.2 us; nothing encodes it."""

    t_s: float
    ids: IntArray  # vehicle ids (entry order)
    seg: IntArray  # current segment
    move: IntArray  # movement that led into the segment (-1 on an entry segment)
    s_m: FloatArray  # signed position relative to the segment's stop line [m]
    v_mps: FloatArray
    a_mps2: FloatArray
    entered: NDArray[np.bool_]  # entered its segment during the last step (or just admitted)
    leader: IntArray  # row index (into these arrays) of the vehicle ahead, -1 if none
    leader_s_m: FloatArray  # leader position in this vehicle's frame (+inf if none) [m]
    leader_same_segment: NDArray[np.bool_]
    next_seg: IntArray  # next segment on the route (-1 on the exit segment)
    #: The vehicle turns into its leader's lane by another movement and has not reached its
    #: merge point yet: the two are not in one lane (no body overlap is possible), but the
    #: follower must still plan behind the leader.
    leader_merging: NDArray[np.bool_] | None = None


class Plant(Protocol):
    """What every plant (bundled grid, Zenoh plant node, SUMO bridge) offers a controller."""

    dt_s: float
    t_s: float
    """Simulated time of the current state [s]."""

    def observe(self) -> Observation:
        """Current state of the active vehicles."""
        ...

    def apply(
        self, jerk_mps3: FloatArray | None = None, accel_mps2: FloatArray | None = None
    ) -> None:
        """Apply one command per observed vehicle (in observation order) and advance one step."""
        ...

    @property
    def finished(self) -> bool:
        """True when every vehicle of the demand has left the network."""
        ...
