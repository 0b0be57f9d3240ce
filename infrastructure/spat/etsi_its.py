"""ETSI ITS message framing (TS 103 301): the ``ItsPduHeader`` and strict UPER encode/decode.

SPATEM and MAPEM (:mod:`infrastructure.spat.etsi_spatem`, :mod:`infrastructure.spat.etsi_mapem`) are
the
ETSI envelopes of the SAE J2735 / ISO TS 19091 ``SPAT`` and ``MapData``: an ``ItsPduHeader``
(``protocolVersion``, ``messageID``, ``stationID``) followed by the payload, encoded in ASN.1
unaligned PER. The ASN.1 modules are the ones pycrate ships precompiled
(``pycrate_asn1dir.ITS_IS``: ``SPATEM-PDU-Descriptions``, ``MAPEM-PDU-Descriptions``,
``DSRC``, ``ITS-Container``); pycrate (LGPL) is an optional dependency (the ``etsi`` extra),
imported on first use, never copied.

Decoding is strict: empty, truncated, garbage or over-long input, a header announcing another
message, or a value outside our schema raises :class:`EtsiDecodeError` (a :class:`ValueError`)
whose text names the message and what failed; pycrate's own exceptions never escape.

Pure conversion: no zenoh, no I/O, no clock reads.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from types import ModuleType
from typing import Any, Final

__all__ = [
    "ITS_PROTOCOL_VERSION",
    "MESSAGE_ID_MAPEM",
    "MESSAGE_ID_SPATEM",
    "STATION_ID_MAX",
    "EtsiDecodeError",
    "EtsiEncodeError",
    "EtsiUnavailableError",
    "decode_uper",
    "encode_uper",
    "its_modules",
]

ITS_PROTOCOL_VERSION: Final = 2
"""``ItsPduHeader.protocolVersion`` we write and require when decoding. ETSI's ASN.1 of
TS 103 301 V2 (``SPATEM-PDU-Descriptions``/``MAPEM-PDU-Descriptions`` on forge.etsi.org,
``is_ts103301``) says it "shall be set to 2"; the header's UPER layout (8 + 8 + 32 bits) is
the same in the ITS-Container header pycrate's modules use. Input with another version is
refused with the value named."""
MESSAGE_ID_SPATEM: Final = 4
"""``ItsPduHeader.messageID`` of a SPATEM (``spatem`` in ITS-Container)."""
MESSAGE_ID_MAPEM: Final = 5
"""``ItsPduHeader.messageID`` of a MAPEM (``mapem`` in ITS-Container)."""
STATION_ID_MAX: Final = 4_294_967_295
"""Largest ``StationID``."""

_LOCK = threading.Lock()
"""pycrate's ASN.1 objects are module-level singletons holding the last value: one user at a
time."""
_MODULES: ModuleType | None = None


class EtsiUnavailableError(ImportError):
    """pycrate (the ``etsi`` extra) is not installed."""


class EtsiEncodeError(ValueError):
    """A value cannot be written as the ETSI message (names the field, value and limit)."""


class EtsiDecodeError(ValueError):
    """Bytes are not a valid message of the expected kind (names what failed)."""


def its_modules() -> ModuleType:
    """pycrate's compiled ETSI ITS modules (``pycrate_asn1dir.ITS_IS``), loaded once."""
    global _MODULES
    if _MODULES is None:
        try:
            from pycrate_asn1dir import ITS_IS
        except ImportError as exc:
            raise EtsiUnavailableError(
                "ETSI SPATEM/MAPEM need pycrate: pip install 'kuramoto-v2x[etsi]' "
                f"({exc})"
            ) from exc
        _MODULES = ITS_IS
    return _MODULES


def header(message_id: int, station_id: int) -> dict[str, int]:
    """The ``ItsPduHeader`` value of a message from ``station_id``."""
    if not 0 <= station_id <= STATION_ID_MAX:
        raise EtsiEncodeError(
            f"header.stationID={station_id} outside 0..{STATION_ID_MAX}"
        )
    return {
        "protocolVersion": ITS_PROTOCOL_VERSION,
        "messageID": message_id,
        "stationID": station_id,
    }


def encode_uper(pdu: Callable[[], Any], what: str, value: dict[str, Any]) -> bytes:
    """UPER bytes of ``value`` for the pycrate PDU returned by ``pdu``; any pycrate refusal
    becomes :class:`EtsiEncodeError` naming ``what``."""
    with _LOCK:
        obj = pdu()
        try:
            obj.set_val(value)
            return bytes(obj.to_uper())
        except Exception as exc:  # pycrate raises many types; the text names the field
            raise EtsiEncodeError(f"{what}: cannot encode: {exc}") from None


def decode_uper(pdu: Callable[[], Any], what: str, data: bytes, message_id: int) -> Any:
    """The pycrate value of UPER ``data`` for the PDU returned by ``pdu``, checked.

    Refused (:class:`EtsiDecodeError`): non-bytes or empty input, bytes pycrate cannot decode
    (truncated, garbage), a header whose ``protocolVersion`` or ``messageID`` is not ours
    (checked first: the clearest diagnosis of another message), and trailing bytes after the
    message."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise EtsiDecodeError(f"{what}: input must be bytes, got {type(data).__name__}")
    raw = bytes(data)
    if not raw:
        raise EtsiDecodeError(f"{what}: empty input (0 bytes)")
    with _LOCK:
        obj = pdu()
        try:
            obj.from_uper(raw)
            value = obj.get_val()
            used = len(obj.to_uper())
        except Exception as exc:  # pycrate raises many types on truncated/garbage input
            raise EtsiDecodeError(
                f"{what}: not a valid UPER {what} ({len(raw)} bytes; truncated or corrupt?): "
                f"{type(exc).__name__}: {exc}"
            ) from None
    hdr = value["header"]
    if hdr["protocolVersion"] != ITS_PROTOCOL_VERSION:
        raise EtsiDecodeError(
            f"{what}: header.protocolVersion={hdr['protocolVersion']}, "
            f"expected {ITS_PROTOCOL_VERSION}"
        )
    if hdr["messageID"] != message_id:
        raise EtsiDecodeError(
            f"{what}: header.messageID={hdr['messageID']}, expected {message_id} ({what})"
        )
    if used < len(raw):
        raise EtsiDecodeError(
            f"{what}: {len(raw) - used} trailing byte(s) after the message "
            f"(input {len(raw)} bytes, message {used} bytes)"
        )
    return value
