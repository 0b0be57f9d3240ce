"""ACL denials from zenoh's access-control trace log (:class:`AclDenialLog`); no zenoh import.

Zenoh 1.10.2 has no setting that logs a denied message: its access-control interceptor
(``zenoh::net::routing::interceptor::access_control``) logs its decisions at *trace* level only
(the maintainers asked for trace at most, zenoh PR 683), to the process's stdout: when a face
first uses a key expression, one line per message type and flow, allowed or denied, naming the
subject (``<zid> on Interface(lo)+CertCommonName(vehicle-1)+Transport(Tls)+<zid> is
unauthorized to Put (ingress) on <key>``), also for message types never sent; then one line per
message, ``Using cached result: <zid> is (un)authorized to <action> (<flow>) on <key>``
(measured: ``bench/acl_trace_probe.py``, 100 denied puts, 100 such lines). Allowed messages
are the bulk (about 44 lines per plant step with 8 agents), so the router reads the trace
itself (:mod:`infrastructure.roadside.router`) and keeps only denials: each cached-result denial is
one
denied message, its subject's identity learnt from the face's first lines.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Final

__all__ = ["ACL_LOG_FILTER", "ACL_TARGET", "AclDenialLog", "Denial"]

ACL_TARGET: Final = "zenoh::net::routing::interceptor::access_control"
ACL_LOG_FILTER: Final = f"error,{ACL_TARGET}=trace"
"""The zenoh log filter the router starts with (``RUST_LOG`` overrides it)."""

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_SUBJECT = re.compile(
    r"(?P<zid>[0-9a-f]{8,32}) on (?P<desc>\S+) is (?:un)?authorized to"
)
_IDENT = re.compile(r"(?:CertCommonName|Username)\((?P<name>[^)]*)\)")
_CACHED_DENIAL = re.compile(
    r"Using cached result: (?P<zid>[0-9a-f]{8,32}) is unauthorized to (?P<action>.+?) "
    r"\((?P<flow>ingress|egress)\) on (?P<key>\S+)"
)


@dataclass(frozen=True)
class Denial:
    """One denied message."""

    identity: str
    """Certificate common name or user name (the zid if the subject had neither)."""
    action: str
    """Zenoh's message type (``Put``, ``Delete``, ``Query``, ``Declare Liveliness
    Subscriber``, ...)."""
    flow: str
    """``ingress`` (sent by the identity) or ``egress`` (towards it)."""
    key: str


@dataclass
class AclDenialLog:
    """Feed it zenoh log lines; it counts the denials by identity, action, flow and key."""

    identities: dict[str, str] = field(default_factory=dict)
    """zid -> identity, learnt from the subject descriptions."""
    counts: dict[tuple[str, str, str, str], int] = field(default_factory=dict)
    acl_lines: int = 0
    """Access-control lines read (allowed ones included)."""

    def feed(self, line: str) -> Denial | None:
        """The denial ``line`` reports, if any (other lines only teach identities)."""
        if ACL_TARGET not in line:
            return None
        self.acl_lines += 1
        text = _ANSI.sub("", line)
        m = _CACHED_DENIAL.search(text)
        if m is None:
            s = _SUBJECT.search(text)
            if s is not None and s["zid"] not in self.identities:
                ident = _IDENT.search(s["desc"])
                self.identities[s["zid"]] = ident["name"] if ident else s["zid"]
            return None
        d = Denial(self.identities.get(m["zid"], m["zid"]), m["action"], m["flow"], m["key"])
        k = (d.identity, d.action, d.flow, d.key)
        self.counts[k] = self.counts.get(k, 0) + 1
        return d

    def count(self, d: Denial) -> int:
        """Denials so far of ``d``'s identity, action, flow and key."""
        return self.counts.get((d.identity, d.action, d.flow, d.key), 0)

    def report(self) -> dict[str, Any]:
        """``acl`` block of the router's report."""
        return {
            "denied": sum(self.counts.values()),
            "denied_by": [
                {"identity": i, "action": a, "flow": f, "key": k, "count": n}
                for (i, a, f, k), n in sorted(self.counts.items())
            ],
            "acl_log_lines": self.acl_lines,
        }
