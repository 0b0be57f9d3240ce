"""The msgspec JSON encoder and the strict per-model decoders behind :func:`wire.encode` and
:func:`wire.decode`.

Encoding: compact JSON (UTF-8, no whitespace, fields in declaration order, header first, the
elements of a set sorted), byte-compatible in content with the pydantic codec it replaced, so a
capture stays readable and old and new processes understand each other. Measured against
MessagePack with the same structs by ``bench/bench_codec.py``; see the choice recorded there.

Every field is a msgspec type, SPaT's nested :class:`agent.wire.spat_model.SpatMessage`
included (it was a pydantic model validated on the side; the old and new codecs refuse the
same malformed inputs: ``tests/agent/wire/test_codec_oracle.py``), so one decoder checks a
whole message in C and no pydantic is imported.
"""

from __future__ import annotations

from typing import Any, Final

import msgspec
import numpy as np


def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"cannot encode {type(obj).__name__} {obj!r}")


_ENCODER: Final = msgspec.json.Encoder(enc_hook=_enc_hook, order="deterministic")
_DECODERS: dict[type, Any] = {}


def encoder() -> msgspec.json.Encoder:
    """The one JSON encoder of wire messages."""
    return _ENCODER


def decoder(model: type) -> Any:
    """The strict JSON decoder of ``model`` (a :class:`msgspec.json.Decoder`, built once per
    model)."""
    dec = _DECODERS.get(model)
    if dec is None:
        dec = _DECODERS[model] = msgspec.json.Decoder(model)
    return dec
