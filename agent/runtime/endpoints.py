"""Zenoh endpoint strings (``<protocol>/<host>:<port>``), checked without zenoh so that the
config models (:mod:`agent.runtime.process_config`) refuse a bad ``--connect`` before any session
opens."""

from __future__ import annotations

import re

__all__ = ["validate_endpoint"]

_ENDPOINT = re.compile(r"^(?P<proto>[a-z0-9-]+)/(?P<addr>[^?#]+)(?P<rest>[?#].*)?$")
_HOST_PORT = re.compile(r"^(?P<host>\[[0-9a-fA-F:.]+\]|[A-Za-z0-9.-]+):(?P<port>[0-9]{1,5})$")
_IP_PROTOCOLS = frozenset({"tcp", "udp", "tls", "quic", "ws"})
_OTHER_PROTOCOLS = frozenset({"unixsock-stream", "unixpipe", "serial", "vsock"})


def validate_endpoint(endpoint: str) -> str:
    """Return ``endpoint`` if it looks like ``<proto>/<host>:<port>``; else raise ValueError.

    Zenoh itself only checks the ``<proto>/<address>`` shape at config time and fails later,
    so ports and protocols are checked here to give an early, clear error.
    """
    m = _ENDPOINT.match(endpoint) if isinstance(endpoint, str) else None
    if m is None:
        raise ValueError(
            f"endpoint {endpoint!r} is not of the form <protocol>/<address>, "
            "e.g. tcp/127.0.0.1:7447"
        )
    proto, addr = m.group("proto"), m.group("addr")
    if proto in _OTHER_PROTOCOLS:
        return endpoint
    if proto not in _IP_PROTOCOLS:
        known = ", ".join(sorted(_IP_PROTOCOLS | _OTHER_PROTOCOLS))
        raise ValueError(f"endpoint {endpoint!r}: unknown protocol {proto!r} (known: {known})")
    hp = _HOST_PORT.match(addr)
    if hp is None:
        raise ValueError(f"endpoint {endpoint!r}: address {addr!r} is not <host>:<port>")
    port = int(hp.group("port"))
    if not 0 <= port <= 65535:
        raise ValueError(f"endpoint {endpoint!r}: port {port} is outside 0..65535")
    return endpoint
