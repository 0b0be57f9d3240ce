"""SPATEM (ETSI TS 103 301, UPER via pycrate): golden file with hand-worked values, round
trips of the broadcaster's messages, and strict refusal of bad input."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pycrate_asn1dir import ITS_IS

from agent.design.network_design import design
from agent.scenario.model import PAPER
from agent.wire.spat_model import (
    FAILSAFE_STATUS,
    IntersectionStatusFlag,
    MovementEvent,
    MovementState,
)
from infrastructure.spat.build import build_spat, failsafe_spat
from infrastructure.spat.etsi_its import EtsiDecodeError, EtsiEncodeError
from infrastructure.spat.etsi_spatem import (
    decode_spatem,
    encode_spatem,
    flags_from_status,
    status_value,
)
from infrastructure.spat.plan import SpatNodeConfig, signal_specs, timing_params

GOLDEN = Path(__file__).parent / "golden" / "spatem_paper_I00_t0.25s.uper"
T0_UTC_S = datetime(2026, 1, 1, tzinfo=UTC).timestamp()
DSG = design(PAPER)
SPECS = signal_specs(DSG)
TIMING = timing_params(DSG, PAPER, SpatNodeConfig())


def _golden_message() -> bytes:
    """What the broadcaster sends for I00 at 2026-01-01T00:00:00.25Z with Psi = pi/4 (locked)."""
    msg = build_spat(SPECS[:1], TIMING, 0.25 * math.pi, 1.0, T0_UTC_S + 0.25, 0)
    return encode_spatem(msg, station_id=1)


def test_golden_spatem_decodes_to_the_hand_worked_values() -> None:
    """Hand-worked from the paper design (omega = pi rad/s, so T = 2 s; lambda = 20 m,
    S = 6 m, v_d = 10 m/s; box 10 m so A_pC = 5 m, eta = pi S / lambda; amber 0.1 s).

    Green + amber = (lambda/2 - S)/v_d = 0.4 s, centred on the stop-line crossing: the
    horizontal approach H0-0 (group 1) crosses at Psi = 0 (mod 2 pi), i.e. t = 0, 2, 4 s, so
    green [-0.2, 0.1) s, amber [0.1, 0.2) s, red [0.2, 1.8) s; the vertical one V0-0
    (group 2) pi later: green [0.8, 1.1), amber [1.1, 1.2), red [1.2, 2.8) s. The message is
    at t = 0.25 s after 2026-01-01T00:00:00Z: minute of the year 0, 250 ms into the minute,
    TimeMarks in tenths of a second of the hour (-0.8 s is 3599.2 s of the previous hour:
    35992); nextTime = startTime + T."""
    data = GOLDEN.read_bytes()
    # ItsPduHeader: protocolVersion 2 (8 bits), messageID 4 = spatem (8 bits), stationID 1
    # (32 bits); then SPAT's extension bit 0, presence bits timeStamp 1, name 0, regional 0,
    # and the first 4 of timeStamp's 20 bits (0): 0b0100_0000.
    assert data[:7] == bytes([0x02, 0x04, 0x00, 0x00, 0x00, 0x01, 0x40])
    pdu = ITS_IS.SPATEM_PDU_Descriptions.SPATEM
    pdu.from_uper(data)
    v = pdu.get_val()
    assert v["header"] == {"protocolVersion": 2, "messageID": 4, "stationID": 1}
    assert v["spat"]["timeStamp"] == 0
    (ist,) = v["spat"]["intersections"]
    assert ist["name"] == "I00"
    assert ist["id"] == {"id": 1}
    assert ist["revision"] == 0
    # trafficDependentOperation is named bit 6 of 16: 1 << (15 - 6)
    assert ist["status"] == (512, 16)
    assert ist["moy"] == 0
    assert ist["timeStamp"] == 250
    red, green, amber = "stop-And-Remain", "protected-Movement-Allowed", "protected-clearance"
    expected = {
        1: ("H0-0", [(red, 2, 18, 22), (green, 18, 21, 38), (amber, 21, 22, 41),
                     (red, 22, 38, 42)]),
        2: ("V0-0", [(red, 35992, 8, 12), (green, 8, 11, 28), (amber, 11, 12, 31),
                     (red, 12, 28, 32)]),
    }
    assert [ms["signalGroup"] for ms in ist["states"]] == [1, 2]
    for ms in ist["states"]:
        name, events = expected[ms["signalGroup"]]
        assert ms["movementName"] == name
        assert len(ms["state-time-speed"]) == len(events)
        for ev, (state, start, end, nxt) in zip(ms["state-time-speed"], events, strict=True):
            assert ev["eventState"] == state
            # locked (r = 1): minEndTime = maxEndTime = likelyTime
            assert ev["timing"] == {
                "startTime": start, "minEndTime": end, "maxEndTime": end,
                "likelyTime": end, "nextTime": nxt,
            }


def test_golden_spatem_is_what_the_encoder_writes_today() -> None:
    data = GOLDEN.read_bytes()
    assert _golden_message() == data
    station, msg = decode_spatem(data)
    assert station == 1
    assert msg == build_spat(SPECS[:1], TIMING, 0.25 * math.pi, 1.0, T0_UTC_S + 0.25, 0)


def test_status_bits_first_named_bit_is_the_msb() -> None:
    assert status_value(frozenset({IntersectionStatusFlag.MANUAL_CONTROL_IS_ENABLED})) == (
        1 << 15, 16)
    assert status_value(FAILSAFE_STATUS) == ((1 << 13) | (1 << 7), 16)  # bits 2 and 8
    for flags in (frozenset(), FAILSAFE_STATUS, frozenset(IntersectionStatusFlag)):
        assert flags_from_status(status_value(flags)) == flags


@settings(max_examples=60, deadline=None)
@given(
    psi=st.floats(0.0, 2 * math.pi, exclude_max=True),
    r=st.floats(0.5, 1.0),
    now_s=st.floats(T0_UTC_S, T0_UTC_S + 360 * 86400.0),
    revision=st.integers(0, 127),
    station=st.integers(0, 4_294_967_295),
    k=st.integers(0, len(SPECS) - 1),
)
def test_round_trip_of_the_broadcasters_messages(
    psi: float, r: float, now_s: float, revision: int, station: int, k: int
) -> None:
    for msg in (
        build_spat([SPECS[k]], TIMING, psi, r, now_s, revision),
        build_spat(SPECS, TIMING, psi, r, now_s, revision),
        failsafe_spat([SPECS[k]], now_s, revision),
    ):
        assert decode_spatem(encode_spatem(msg, station_id=station)) == (station, msg)


def _valid() -> bytes:
    return _golden_message()


def test_every_truncation_is_refused_with_a_clear_error() -> None:
    data = _valid()
    for cut in range(len(data)):
        with pytest.raises(EtsiDecodeError, match="SPATEM: ") as info:
            decode_spatem(data[:cut])
        text = str(info.value)
        assert ("truncated or corrupt" in text or "empty input" in text), text


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (b"", "empty input"),
        (b"\xff" * 40, "truncated or corrupt"),
        (b"\x00" * 130, "protocolVersion=0, expected 2"),
        (b"\x03" + _golden_message()[1:], "protocolVersion=3, expected 2"),
        (b"\x02\x05" + _golden_message()[2:], "messageID=5, expected 4"),
        (_golden_message() + b"\x00", "1 trailing byte(s)"),
    ],
)
def test_garbage_is_refused_naming_what_failed(data: bytes, needle: str) -> None:
    with pytest.raises(EtsiDecodeError, match="SPATEM") as info:
        decode_spatem(data)
    assert needle in str(info.value)
    assert isinstance(info.value, ValueError)


def test_non_bytes_input_is_refused() -> None:
    with pytest.raises(EtsiDecodeError, match="input must be bytes, got str"):
        decode_spatem("0204")  # type: ignore[arg-type]


@settings(max_examples=200, deadline=None)
@given(data=st.binary(min_size=0, max_size=200))
def test_random_bytes_raise_only_the_clear_error(data: bytes) -> None:
    try:
        decode_spatem(data)
    except EtsiDecodeError as exc:
        assert str(exc).startswith("SPATEM: ")


def test_fields_we_do_not_model_are_refused_by_name() -> None:
    pdu = ITS_IS.SPATEM_PDU_Descriptions.SPATEM
    pdu.from_uper(_valid())
    value = pdu.get_val()
    value["spat"]["intersections"][0]["enabledLanes"] = [1, 2]
    pdu.set_val(value)
    with pytest.raises(EtsiDecodeError, match=r"intersections\[0\] carries \['enabledLanes'\]"):
        decode_spatem(pdu.to_uper())


def test_values_outside_our_schema_are_refused() -> None:
    pdu = ITS_IS.SPATEM_PDU_Descriptions.SPATEM
    pdu.from_uper(_valid())
    value = pdu.get_val()
    value["spat"]["intersections"][0]["states"][0]["signalGroup"] = 0  # ours: 1..255
    pdu.set_val(value)
    with pytest.raises(EtsiDecodeError, match="signal_group"):
        decode_spatem(pdu.to_uper())


def test_encoding_refuses_what_the_standard_cannot_hold() -> None:
    msg = build_spat(SPECS[:1], TIMING, 0.0, 1.0, T0_UTC_S, 0)
    with pytest.raises(EtsiEncodeError, match=r"header.stationID=-1 outside 0..4294967295"):
        encode_spatem(msg, station_id=-1)
    ist = msg.intersections[0]
    long_name = ist.model_copy(
        update={"states": (ist.states[0].model_copy(update={"movement_name": "x" * 64}),)}
    )
    bad = msg.model_copy(update={"intersections": (long_name,)})
    with pytest.raises(EtsiEncodeError, match=r"states\[0\]\.movementName='x+': a Descr"):
        encode_spatem(bad, station_id=1)
    ev = ist.states[0].state_time_speed[0]
    many = MovementState(signal_group=1, state_time_speed=tuple([ev] * 17))
    bad = msg.model_copy(update={"intersections": (ist.model_copy(update={"states": (many,)}),)})
    with pytest.raises(EtsiEncodeError, match="state-time-speed has 17 entries.*at most 16"):
        encode_spatem(bad, station_id=1)
    assert isinstance(ev, MovementEvent)
