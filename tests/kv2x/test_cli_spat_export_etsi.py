"""``kv2x spat-export --scenario paper --format etsi``: every file decodes with pycrate's ETSI
modules, the MAPEMs cover the 9 intersections, every SPATEM agrees field by field with the JSON
of the same instant, every movement is green at some time and no SPATEM shows conflicting
movements green together.

The checks read the files with pycrate directly (not through our decoder) and compare against
the JSON and the network design, so an encoder and decoder that agreed on a wrong mapping would
still fail here."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from pycrate_asn1dir import ITS_IS

from agent.design.network_design import design
from agent.scenario.model import PAPER
from infrastructure.spat.etsi_mapem import decode_mapem
from infrastructure.spat.etsi_spatem import decode_spatem
from kv2x.cli import main

CYCLE_S = 2.0
"""omega_n = pi rad/s in the paper design."""
STEP_S = 0.1
PROCEED = frozenset({
    "permissive-Movement-Allowed", "protected-Movement-Allowed", "permissive-clearance",
    "protected-clearance", "caution-Conflicting-Traffic",
})
"""States in which a vehicle may enter the box (green or amber)."""


@pytest.fixture(scope="module")
def export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("etsi")
    assert main(["spat-export", "--scenario", "paper", "--format", "etsi", "--out", str(out)]) == 0
    return out


def _pycrate(path: Path) -> dict[str, Any]:
    pdu = (ITS_IS.MAPEM_PDU_Descriptions.MAPEM if "mapem" in path.name
           else ITS_IS.SPATEM_PDU_Descriptions.SPATEM)
    data = path.read_bytes()
    pdu.from_uper(data)
    value: dict[str, Any] = pdu.get_val()
    assert pdu.to_uper() == data, path.name  # the whole file is the message
    return value


def test_every_file_decodes_with_pycrates_etsi_modules(export: Path) -> None:
    files = sorted(export.glob("*.uper"))
    mapems = [p for p in files if "mapem" in p.name]
    spatems = [p for p in files if "spatem" in p.name]
    assert len(mapems) == 9
    assert len(spatems) == 9 * round(CYCLE_S / STEP_S)
    assert len(files) == len(mapems) + len(spatems)
    for p in mapems:
        assert _pycrate(p)["header"]["messageID"] == 5  # mapem
        decode_mapem(p.read_bytes())
    for p in spatems:
        assert _pycrate(p)["header"]["messageID"] == 4  # spatem
        decode_spatem(p.read_bytes())


def _mapem_connections(export: Path) -> dict[str, list[tuple[int, int, int]]]:
    """Per intersection name: (ingress lane, egress lane, signal group) of every connection."""
    out = {}
    for p in sorted(export.glob("mapem_*.uper")):
        (geo,) = _pycrate(p)["map"]["intersections"]
        out[geo["name"]] = [
            (lane["laneID"], c["connectingLane"]["lane"], c["signalGroup"])
            for lane in geo["laneSet"] for c in lane.get("connectsTo", [])
        ]
    return out


def test_mapems_cover_the_nine_intersections(export: Path) -> None:
    net = design(PAPER).network
    conns = _mapem_connections(export)
    assert sorted(conns) == sorted(i.id for i in net.intersections)
    assert len(conns) == 9
    for inter in net.intersections:
        assert (export / f"mapem_{inter.id}.uper").is_file()
        assert len(conns[inter.id]) == len(inter.movements)


def _instants(export: Path) -> list[dict[str, Any]]:
    index = json.loads((export / "etsi_index.json").read_text())
    assert index["cycle_s"] == pytest.approx(CYCLE_S)
    instants: list[dict[str, Any]] = index["instants"]
    return instants


def _opt(d: dict[str, Any], key: str, value: Any) -> None:
    """A JSON ``None`` is an absent ASN.1 OPTIONAL component."""
    if value is None:
        assert key not in d, key
    else:
        assert d[key] == value, (key, d.get(key), value)


def test_every_spatem_agrees_field_by_field_with_its_json(export: Path) -> None:
    status_bit = {name: bit for name, bit in ITS_IS.DSRC.IntersectionStatusObject._cont.items()}
    n = 0
    for inst in _instants(export):
        for iid, names in inst["files"].items():
            v = _pycrate(export / names["spatem"])
            js = json.loads((export / names["json"]).read_text())
            spat = v["spat"]
            _opt(spat, "timeStamp", js["moy"])
            _opt(spat, "name", js["name"])
            assert len(spat["intersections"]) == len(js["intersections"]) == 1
            for a, b in zip(spat["intersections"], js["intersections"], strict=True):
                assert a["name"] == b["name"] == iid
                assert a["id"]["id"] == b["id"]["id"]
                _opt(a["id"], "region", b["id"]["region"])
                assert a["revision"] == b["revision"]
                bits, nbits = a["status"]
                assert nbits == 16
                assert {k for k, i in status_bit.items() if bits >> (15 - i) & 1} == set(
                    b["status"])
                _opt(a, "moy", b["moy"])
                _opt(a, "timeStamp", b["time_stamp"])
                assert len(a["states"]) == len(b["states"])
                for ma, mb in zip(a["states"], b["states"], strict=True):
                    assert ma["signalGroup"] == mb["signal_group"]
                    _opt(ma, "movementName", mb["movement_name"])
                    evs_a, evs_b = ma["state-time-speed"], mb["state_time_speed"]
                    assert len(evs_a) == len(evs_b)
                    for ea, eb in zip(evs_a, evs_b, strict=True):
                        assert ea["eventState"] == eb["event_state"]
                        ta, tb = ea["timing"], eb["timing"]
                        for theirs, ours in (("startTime", "start_time"),
                                             ("minEndTime", "min_end_time"),
                                             ("maxEndTime", "max_end_time"),
                                             ("likelyTime", "likely_time"),
                                             ("confidence", "confidence"),
                                             ("nextTime", "next_time")):
                            _opt(ta, theirs, tb[ours])
            n += 1
    assert n == 9 * round(CYCLE_S / STEP_S)


def _rel(mark: int, now: int) -> int:
    """TimeMark relative to the message time [0.1 s], across the hour wrap."""
    return (mark - now + 18000) % 36000 - 18000


def _conflicts(conns: list[tuple[int, int, int]], ist: dict[str, Any]) -> list[str]:
    """Pairs of conflicting connections whose groups may both proceed, now or announced.

    Two connections from different ingress lanes of one box conflict (in this grid of one-way
    roads they cross at C or merge into the same exit). An event's interval runs from its
    ``startTime`` to its ``likelyTime``."""
    now = (ist["moy"] % 60) * 600 + ist["timeStamp"] // 100
    proceed = {
        ms["signalGroup"]: [
            (_rel(e["timing"]["startTime"], now), _rel(e["timing"]["likelyTime"], now))
            for e in ms["state-time-speed"] if e["eventState"] in PROCEED
        ]
        for ms in ist["states"]
    }
    found = []
    for la, _, ga in conns:
        for lb, _, gb in conns:
            if la >= lb:
                continue  # same ingress lane (no conflict) or pair seen
            for a0, a1 in proceed[ga]:
                for b0, b1 in proceed[gb]:
                    if max(a0, b0) < min(a1, b1):
                        found.append(f"lanes {la} (group {ga}) and {lb} (group {gb}) in "
                                     f"[{max(a0, b0)}, {min(a1, b1)}) tenths")
    return found


def test_every_movement_green_sometime_and_conflicting_movements_never_together(
    export: Path,
) -> None:
    conns = _mapem_connections(export)
    green_seen: set[tuple[str, int]] = set()
    for inst in _instants(export):
        for iid, names in inst["files"].items():
            (ist,) = _pycrate(export / names["spatem"])["spat"]["intersections"]
            for ms in ist["states"]:
                if ms["state-time-speed"][0]["eventState"] == "protected-Movement-Allowed":
                    green_seen.add((iid, ms["signalGroup"]))
            assert _conflicts(conns[iid], ist) == [], names["spatem"]
    every = {(iid, g) for iid, cs in conns.items() for _, _, g in cs}
    assert green_seen == every


def test_the_conflict_check_catches_a_forged_green(export: Path) -> None:
    """Group 2 forged green over the whole announced horizon of an instant where group 1 is
    green: the check must name the pair."""
    conns = _mapem_connections(export)
    (ist,) = _pycrate(export / "spatem_I11_0000.uper")["spat"]["intersections"]
    assert ist["states"][0]["state-time-speed"][0]["eventState"] == "protected-Movement-Allowed"
    for ev in ist["states"][1]["state-time-speed"]:
        ev["eventState"] = "protected-Movement-Allowed"
    found = _conflicts(conns["I11"], ist)
    assert found and all("group 1" in f and "group 2" in f for f in found)


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--step-s", "0"], "--step-s=0.0 must be in [0.01, 2.000] s"),
        (["--utc-start", "yesterday"], "--utc-start='yesterday' is not an ISO 8601 instant"),
        (["--utc-start", "2026-01-01T00:00:00"], "needs a time zone"),
        (["--ref-lat-deg", "95"], "--ref-lat-deg=95.0"),
        (["--ref-lon-deg", "180"], "--ref-lon-deg=180.0"),
    ],
)
def test_bad_etsi_flags_exit_2_naming_the_flag(
    flags: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["spat-export", "--format", "etsi", "--out", str(tmp_path), *flags]) == 2
    assert needle in capsys.readouterr().err
    assert not list(tmp_path.glob("*.uper"))
