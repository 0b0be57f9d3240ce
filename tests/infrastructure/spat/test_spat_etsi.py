"""The broadcaster's ETSI view without zenoh: JSON-only when pycrate is missing (logged once),
encoding failures counted and never raised, SPATEM = the conversion of the wire message."""

from __future__ import annotations

import logging
import sys

import pytest

from agent import wire
from agent.design.network_design import design
from agent.scenario.model import PAPER
from infrastructure.spat import etsi_its
from infrastructure.spat.build import build_spat
from infrastructure.spat.etsi_spatem import decode_spatem
from infrastructure.spat.etsi_view import EtsiView
from infrastructure.spat.plan import SpatNodeConfig, signal_specs, timing_params

DSG = design(PAPER)
SPECS = signal_specs(DSG)
TIMING = timing_params(DSG, PAPER, SpatNodeConfig())
NOW_S = 1_767_225_600.25


def _wire(iid_index: int = 0, intersection_id: str | None = None) -> wire.SpatWireMsg:
    spec = SPECS[iid_index]
    return wire.SpatWireMsg(
        sender_id="spat", epoch=1, seq=0, stamp_ns=int(NOW_S * 1e9),
        intersection_id=intersection_id or spec.intersection_id, failsafe=False,
        coherence_r=1.0, mean_phase_rad=0.5, n_phases=3,
        spat=build_spat([spec], TIMING, 0.5, 1.0, NOW_S, 0),
    )


def test_view_encodes_the_wire_messages_spat_from_its_station() -> None:
    view = EtsiView.create(DSG.network, SPECS, speed_limit_mps=PAPER.speed_limit_mps)
    assert view is not None
    assert sorted(view.mapem) == sorted(s.intersection_id for s in SPECS)
    msg = _wire(4)
    data = view.spatem(msg)
    assert data is not None
    assert decode_spatem(data) == (SPECS[4].j2735_id, msg.spat)
    assert view.counts == {"spatem": 1, "mapem": 0, "errors": 0}


def test_encoding_failure_is_counted_not_raised(caplog: pytest.LogCaptureFixture) -> None:
    view = EtsiView(DSG.network, SPECS, speed_limit_mps=PAPER.speed_limit_mps)
    assert view.spatem(_wire(0, intersection_id="I99")) is None  # no such station
    assert view.counts["errors"] == 1 and view.counts["spatem"] == 0
    assert any("I99: SPATEM not encoded" in r.getMessage() for r in caplog.records)


def test_without_pycrate_the_view_is_none_and_says_so_once(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="kv2x.spat")
    monkeypatch.setattr(etsi_its, "_MODULES", None)
    monkeypatch.setitem(sys.modules, "pycrate_asn1dir", None)  # import raises ImportError
    with pytest.raises(etsi_its.EtsiUnavailableError, match=r"pip install 'kuramoto-v2x\[etsi\]'"):
        etsi_its.its_modules()
    assert EtsiView.create(DSG.network, SPECS, speed_limit_mps=13.89) is None
    notes = [r for r in caplog.records if "ETSI SPATEM/MAPEM not published" in r.getMessage()]
    assert len(notes) == 1
