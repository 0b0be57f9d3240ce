"""What zenoh's access-control log says about denied actions (issue 13, "the router logs every
ACL denial with identity, key and action").

``python bench/acl_trace_probe.py [--puts 100] [--port 0]``

Starts a router child (mutual TLS + the fleet's ACL of a fresh 3-vehicle PKI, 127.0.0.1) with
``RUST_LOG=zenoh::net::routing::interceptor::access_control=trace`` (zenoh writes it to the
child's stdout), connects vehicle-0 and vehicle-1 with their certificates, lets vehicle-1 put
``--puts`` times on vehicle 0's state key (denied) and on its own phase key (allowed), and
prints how many access-control lines appeared before and during the puts, the decisions
(allowed/denied, action, flow, key) and the denied puts among them.

Measured with eclipse-zenoh 1.10.2 (2026-12-18): the decisions are logged when a key
expression is first used by a face, for every message type and both flows (also types never
sent); the 100 denied puts added no line, so a log filter cannot count denials.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from agent import wire  # noqa: E402
from agent.runtime.zenoh_io import wait_matching  # noqa: E402
from infrastructure.security import (  # noqa: E402
    acl,
    pki,
)

ACL_TARGET = "zenoh::net::routing::interceptor::access_control"
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_DECISION = re.compile(
    r"(?:CertCommonName|Username)\((?P<who>[^)]*)\).* is (?P<un>un)?authorized to "
    r"(?P<action>.+?) \((?P<flow>ingress|egress)\) on (?P<key>\S+)"
)
_CHILD = (
    "import sys, zenoh\n"
    "zenoh.init_log_from_env_or('error')\n"
    "s = zenoh.open(zenoh.Config.from_file(sys.argv[1]))\n"
    "print('router listening', flush=True)\n"
    "sys.stdin.read()\n"
    "s.close()\n"
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--puts", type=int, default=100)
    ap.add_argument("--port", type=int, default=0, help="router port (0: a free one)")
    args = ap.parse_args()
    net = "kvaclprobe"
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        fleet = pki.init_pki(d, 3, network=net, force=True, zenoh_configs=False)
        port = args.port
        if port == 0:
            import socket

            with socket.socket() as s:
                s.bind(("127.0.0.1", 0))
                port = s.getsockname()[1]
        ep = f"tls/127.0.0.1:{port}"
        (d / "router.json5").write_text(json.dumps(acl.router_config(fleet, d, listen=[ep])))
        child = subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(d / "router.json5")],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "RUST_LOG": f"error,{ACL_TARGET}=trace"},
        )
        lines: list[str] = []
        ready = threading.Event()

        def read() -> None:
            assert child.stdout is not None
            for line in child.stdout:
                lines.append(_ANSI.sub("", line))
                if "router listening" in line:
                    ready.set()
            ready.set()

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        try:
            if not ready.wait(30.0):
                raise SystemExit("router did not start")

            def client(name: str) -> zenoh.Session:
                conf = acl.client_config(fleet, name, d, connect=[ep])
                return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))

            watcher, intruder = client("vehicle-0"), client("vehicle-1")
            try:
                got: list[str] = []
                watcher.declare_subscriber(wire.state_key(net, "0"),
                                           lambda s: got.append(str(s.key_expr)))
                watcher.declare_subscriber(wire.phase_subscription(net),
                                           lambda s: got.append(str(s.key_expr)))
                block = zenoh.CongestionControl.BLOCK
                forged = intruder.declare_publisher(wire.state_key(net, "0"),
                                                    congestion_control=block)
                own = intruder.declare_publisher(wire.phase_key(net, "I11", "1"),
                                                 congestion_control=block)
                wait_matching(own, 10.0)
                wait_matching(forged, 10.0)
                n_before = len(lines)
                for k in range(args.puts):
                    forged.put(b"forged %d" % k)
                    own.put(b"own %d" % k)
                own.put(b"marker")
                end = threading.Event()
                for _ in range(100):  # the marker follows every put on the same link
                    if wire.phase_key(net, "I11", "1") in got and got.count(got[-1]) > args.puts:
                        break
                    end.wait(0.05)
            finally:
                intruder.close()
                watcher.close()
        finally:
            if child.stdin is not None:
                child.stdin.close()
            child.wait(10.0)
            reader.join(5.0)
    decisions = collections.Counter(
        (m["un"] is not None, m["who"], m["action"], m["flow"], m["key"])
        for line in lines if (m := _DECISION.search(line))
    )
    acl_lines = [ln for ln in lines if ACL_TARGET in ln]
    print(f"access-control lines: {len(acl_lines)} in all, "
          f"{sum(1 for ln in lines[n_before:] if ACL_TARGET in ln)} during {args.puts} denied and "
          f"{args.puts} allowed puts")
    print(f"received by the watcher: {collections.Counter(got)}")
    during = collections.Counter(
        re.sub(r"^\S+\s+\S+\s+\S+\s+\S+\s+", "", ln).strip()[:160]
        for ln in lines[n_before:] if ACL_TARGET in ln)
    for text, n in during.most_common(4):
        print(f"  during the puts, {n} x: {text}")
    denied = [k for k in decisions if k[0]]
    print(f"decisions: {len(decisions)} distinct, {len(denied)} denials")
    for k, n in sorted(decisions.items()):
        if k[0] and k[2] == "Put" and k[3] == "ingress":
            print(f"  denied put: identity {k[1]}, key {k[4]}: logged {n} time(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
