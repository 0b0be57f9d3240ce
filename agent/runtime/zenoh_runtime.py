"""Zenoh's own threads in an agent process: the ``ZENOH_RUNTIME`` variable (no zenoh import).

zenoh (Rust, tokio) runs its work on five runtimes, ``app``, ``acc``, ``tx``, ``rx`` and
``net`` (zenoh 1.x, ``commons/zenoh-runtime``), each with its worker threads (1, 1, 1, 2 and 1
by default) and blocking threads started on demand. It reads their parameters once, from the
environment variable ``ZENOH_RUNTIME`` in RON syntax, when the process first uses a runtime
(the first session opened), and panics on a value it cannot parse. A runtime may hand its work
over to another one (``(handover: app)``).

An onboard agent has one session with one link (to its router) and little traffic:
:data:`AGENT_ZENOH_RUNTIME` hands every runtime over to ``app`` with one worker thread and
one blocking thread. :func:`check_zenoh_runtime` refuses what zenoh would panic on (so that
the error names the setting) and :func:`use_zenoh_runtime` puts the value into the process's
environment unless ``ZENOH_RUNTIME`` is already there (the user's own wins). The agent's
batch size (:data:`AGENT_BATCH_BYTES`, the ``zenoh_batch_bytes`` setting) is declared here too,
with the other zenoh knobs of the agent process that its settings name without importing zenoh.
"""

from __future__ import annotations

import re
from collections.abc import MutableMapping
from typing import Final

__all__ = [
    "AGENT_BATCH_BYTES", "AGENT_ZENOH_RUNTIME", "MAX_BATCH_BYTES", "MIN_BATCH_BYTES", "RUNTIMES",
    "ZENOH_RUNTIME_ENV", "check_zenoh_runtime",
    "use_zenoh_runtime",
]

ZENOH_RUNTIME_ENV: Final = "ZENOH_RUNTIME"
"""The environment variable zenoh reads its runtimes' parameters from."""

RUNTIMES: Final = ("app", "acc", "tx", "rx", "net")
"""zenoh's runtimes, as ``ZENOH_RUNTIME`` names them."""

AGENT_ZENOH_RUNTIME: Final = (
    "(app: (worker_threads: 1, max_blocking_threads: 1), acc: (handover: app), "
    "tx: (handover: app), rx: (handover: app), net: (handover: app))"
)
"""The agent's default: one runtime (``app``) with one worker and one blocking thread, the
others handed over to it (zenoh's default starts six workers: 2 for ``rx``, 1 for each
other runtime)."""

MIN_BATCH_BYTES: Final = 2048
"""The smallest zenoh batch a kv2x session is given [bytes] (a state naming 50 active vehicles
is about 1 KB; a larger message is fragmented)."""
MAX_BATCH_BYTES: Final = 65535
"""zenoh's largest (and default) batch size [bytes]."""
AGENT_BATCH_BYTES: Final = 8192
"""The agent session's batch and receive-buffer size (the agent setting ``zenoh_batch_bytes``;
:func:`agent.runtime.zenoh_config.make_config`)."""

_ENTRY = re.compile(r"\s*(\w+)\s*:\s*\(([^()]*)\)\s*(?:,|$)")
_PARAM = re.compile(r"\s*(\w+)\s*:\s*(\w+)\s*(?:,|$)")
_COUNTS: Final = ("worker_threads", "max_blocking_threads")
_MAX_THREADS: Final = 1024


def check_zenoh_runtime(text: str) -> str:
    """``text`` if it is empty (zenoh's defaults) or a ``ZENOH_RUNTIME`` value of the form
    ``(rt: (param: value, ...), ...)``: ``rt`` one of :data:`RUNTIMES` (each at most once),
    ``worker_threads`` and ``max_blocking_threads`` integers in [1, 1024], ``handover`` a
    runtime that does not hand over itself. ValueError naming the part, its value and the
    limit otherwise."""
    body = text.strip()
    if not body:
        return text
    if not (body.startswith("(") and body.endswith(")")):
        raise ValueError(f"{text!r} must be empty or a RON tuple '(rt: (...), ...)'")
    inner, pos, params = body[1:-1].strip(), 0, {}
    while pos < len(inner):
        m = _ENTRY.match(inner, pos)
        if m is None:
            raise ValueError(f"{text!r}: cannot parse {inner[pos:]!r} (expected "
                             f"'rt: (param: value, ...)' with rt one of {', '.join(RUNTIMES)})")
        name = m.group(1)
        if name not in RUNTIMES or name in params:
            raise ValueError(f"{text!r}: runtime {name!r} must be one of {', '.join(RUNTIMES)}"
                             ", each at most once")
        params[name] = _runtime_params(text, name, m.group(2))
        pos = m.end()
    for name, values in params.items():
        target = values.get("handover")
        if target is not None and params.get(target, {}).get("handover") is not None:
            raise ValueError(f"{text!r}: {name} hands over to {target!r}, which hands over "
                             "itself (one hop at most)")
    return text


def _runtime_params(text: str, name: str, body: str) -> dict[str, str]:
    """The parameters of runtime ``name`` (``body``: inside its parentheses); ValueError."""
    out: dict[str, str] = {}
    pos, body = 0, body.strip()
    while pos < len(body):
        m = _PARAM.match(body, pos)
        if m is None:
            raise ValueError(f"{text!r}: {name}: cannot parse {body[pos:]!r} (expected "
                             "'param: value, ...')")
        key, value = m.group(1), m.group(2)
        if key in _COUNTS:
            if not value.isdigit() or not 1 <= int(value) <= _MAX_THREADS:
                raise ValueError(f"{text!r}: {name}.{key}={value!r} must be an integer in "
                                 f"[1, {_MAX_THREADS}]")
        elif key == "handover":
            if value not in RUNTIMES:
                raise ValueError(f"{text!r}: {name}.handover={value!r} must be one of "
                                 f"{', '.join(RUNTIMES)}")
        else:
            raise ValueError(f"{text!r}: {name}.{key} is not a parameter (worker_threads, "
                             "max_blocking_threads, handover)")
        if key in out:
            raise ValueError(f"{text!r}: {name}.{key} given twice")
        out[key] = value
        pos = m.end()
    return out


def use_zenoh_runtime(value: str, environ: MutableMapping[str, str]) -> str | None:
    """Set ``environ[ZENOH_RUNTIME]`` to ``value`` (checked) unless the variable is already
    set or ``value`` is empty; the value in effect (None: zenoh's defaults). Call it before the
    process opens its first zenoh session: zenoh reads the variable only then."""
    check_zenoh_runtime(value)
    if ZENOH_RUNTIME_ENV in environ:
        return environ[ZENOH_RUNTIME_ENV]
    if not value.strip():
        return None
    environ[ZENOH_RUNTIME_ENV] = value
    return value
