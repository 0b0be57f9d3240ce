"""The ETSI view of the SPaT broadcaster: a SPATEM beside every JSON SPaT message and the MAPEM
of every intersection, for :mod:`infrastructure.spat.node` to publish on the ``etsi`` keys
(:func:`wire.spatem_key`, :func:`wire.mapem_key`).

The MAPEMs are encoded once from the design (they change only with it) and republished every
:data:`MAPEM_PERIOD_S`; a SPATEM is the conversion of the ``spat`` of the wire message
(:func:`infrastructure.spat.etsi_spatem.encode_spatem`), station id = the intersection's J2735 id.
pycrate is optional (the ``etsi`` extra): without it :meth:`EtsiView.create` logs once and
returns ``None`` and the broadcaster publishes JSON only. An encoding failure is counted and
logged, never raised: the JSON SPaT keeps flowing. No zenoh here.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Final

from agent.design.network import Network
from agent.wire.spat_msg import SpatWireMsg
from infrastructure.spat.windows import IntersectionSignalSpec

LOG = logging.getLogger("kv2x.spat")

MAPEM_PERIOD_S: Final = 1.0
"""MAPEM republication period [s] (MAPs change only with the design)."""


class EtsiView:
    """MAPEM bytes per intersection and the SPATEM of each broadcaster message."""

    def __init__(
        self, net: Network, specs: Sequence[IntersectionSignalSpec], *, speed_limit_mps: float
    ) -> None:
        from infrastructure.spat.etsi_mapem import MapemGeometry, encode_mapem

        geo = MapemGeometry(speed_limit_mps=speed_limit_mps)
        self.station = {s.intersection_id: s.j2735_id for s in specs}
        self.mapem = {
            s.intersection_id: encode_mapem(net, s, geo, station_id=s.j2735_id) for s in specs
        }
        self.counts = {"spatem": 0, "mapem": 0, "errors": 0}

    @classmethod
    def create(
        cls, net: Network, specs: Sequence[IntersectionSignalSpec], *, speed_limit_mps: float
    ) -> EtsiView | None:
        """The view, or ``None`` (logged once) when pycrate is not installed."""
        from infrastructure.spat.etsi_its import EtsiUnavailableError, its_modules

        try:
            its_modules()
        except EtsiUnavailableError as exc:
            LOG.info("ETSI SPATEM/MAPEM not published: %s", exc)
            return None
        return cls(net, specs, speed_limit_mps=speed_limit_mps)

    def spatem(self, msg: SpatWireMsg) -> bytes | None:
        """The SPATEM of ``msg.spat``; ``None`` (counted, logged) if it cannot be encoded."""
        from infrastructure.spat.etsi_spatem import encode_spatem

        try:
            data = encode_spatem(msg.spat, station_id=self.station[msg.intersection_id])
        except (ValueError, KeyError) as exc:
            self.counts["errors"] += 1
            LOG.error("%s: SPATEM not encoded: %s", msg.intersection_id, exc)
            return None
        self.counts["spatem"] += 1
        return data
