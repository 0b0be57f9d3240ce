"""Zenoh router process: ``kv2x router --listen tls/0.0.0.0:7447 --config FILE.json5``.

Opens a session in ``router`` mode on the given endpoint(s) (default ``tcp/127.0.0.1:7447``, or
the endpoints of ``--config`` if given without ``--listen``), with gossip scouting off and
multicast scouting off unless ``--multicast-scouting`` (these flags override the config file),
logs ``router listening on ...`` and runs until SIGINT/SIGTERM, then closes the session and
returns 0. A bad setting or config file returns 2; a session that cannot open, 1.

The flags are the fields of :class:`agent.runtime.process_config.RouterConfig`; each may also
come from ``KV2X_ROUTER_<FIELD>`` (``KV2X_ROUTER_LISTEN``, ``KV2X_ROUTER_INSECURE``, ...) or
the ``[router]`` table of a TOML/JSON5 ``--config-file``, flags first. ``--config`` (alias
``--zenoh-config``) is zenoh's own JSON5 config, passed through.

Security (:func:`security_of`): the router starts only if every listen endpoint is TLS
(``tls/``, ``quic/``) with client authentication (mutual TLS with a CA, or user/password) and
the access control is enabled -- the ``router.json5`` of ``kv2x pki init``. Anything else
(plain TCP, no ACL: development, tests, ``kv2x up`` without ``--secure``) needs ``--insecure``
and is logged as a warning. Without it the router exits 2 naming the setting.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zenoh

from agent.runtime.process import ArgumentParser, stop_on_signals
from agent.runtime.process_config import (
    DEFAULT_LISTEN,
    ConfigError,
    RouterConfig,
    add_config_arguments,
    load_config,
)
from agent.runtime.zenoh_config import make_config
from infrastructure.security.acl_log import ACL_LOG_FILTER, AclDenialLog

__all__ = [
    "CLOSE_TIMEOUT_S", "DEFAULT_LISTEN", "build_parser", "close_within", "listen_endpoints",
    "main", "run_router", "security_of",
]

LOG = logging.getLogger("kv2x.router")

CLOSE_TIMEOUT_S = 5.0
"""How long the router waits for zenoh to close its session on stop before it gives up and
exits anyway (:func:`close_within`)."""


def build_parser(prog: str = "kv2x router") -> argparse.ArgumentParser:
    """The argument parser of the router command (the fields of :class:`RouterConfig`)."""
    parser = ArgumentParser(
        prog=prog, description="Run the kuramoto-v2x Zenoh router (loopback by default)."
    )
    add_config_arguments(parser, RouterConfig)
    return parser


def _json(conf: zenoh.Config, key: str) -> Any:
    try:
        return json.loads(conf.get_json(key))
    except (ValueError, TypeError, zenoh.ZError):
        return None


def listen_endpoints(conf: zenoh.Config) -> list[str]:
    """The router's listen endpoints in ``conf`` (a list, or the ``router`` entry of a
    per-mode dict)."""
    raw = _json(conf, "listen/endpoints")
    if isinstance(raw, dict):
        raw = raw.get("router", [])
    return [str(e) for e in raw] if isinstance(raw, list) else []


def security_of(conf: zenoh.Config) -> list[str]:
    """Why a router config is insecure (empty: every listen endpoint is TLS with client
    authentication -- mTLS with a CA, or user/password -- and access control is enabled)."""
    problems: list[str] = []
    endpoints = listen_endpoints(conf)
    plain = [e for e in endpoints if not e.startswith(("tls/", "quic/"))]
    if not endpoints:
        problems.append("no listen endpoint")
    if plain:
        problems.append(f"plain (non-TLS) listen endpoint {', '.join(plain)}")
    mtls = _json(conf, "transport/link/tls/enable_mtls") is True and bool(
        _json(conf, "transport/link/tls/root_ca_certificate")
    )
    usrpwd = bool(_json(conf, "transport/auth/usrpwd/dictionary_file"))
    if not (mtls or usrpwd):
        problems.append("no client authentication (mutual TLS or user/password)")
    if _json(conf, "access_control/enabled") is not True:
        problems.append("no access control")
    return problems


class AclTrace:
    """Zenoh writes its log to file descriptor 1: route fd 1 through a pipe read on a thread;
    access-control lines go to :class:`AclDenialLog` (denials logged at WARNING), every other
    line to the real stdout."""

    def __init__(self) -> None:
        self.log = AclDenialLog()
        self._out = os.dup(1)
        r, w = os.pipe()
        os.dup2(w, 1)
        os.close(w)
        self._thread = threading.Thread(target=self._read, args=(r,), name="acl-trace",
                                        daemon=True)
        self._thread.start()

    def _read(self, fd: int) -> None:
        with os.fdopen(fd, "r", encoding="utf-8", errors="replace") as pipe:
            for line in pipe:
                try:
                    self._line(line)
                except Exception:  # the router never dies on one log line
                    LOG.exception("router: could not read a zenoh log line")

    def _line(self, line: str) -> None:
        before = self.log.acl_lines
        d = self.log.feed(line)
        if d is not None:
            n = self.log.count(d)
            if n <= 10 or n % 100 == 0:
                LOG.warning("ACL denied: identity %s, %s (%s) on %s (%d so far)", d.identity,
                            d.action, d.flow, d.key, n)
        elif self.log.acl_lines == before:
            os.write(self._out, line.encode("utf-8"))

    def close(self) -> None:
        """Restore stdout; the pipe's last writer closes, the reader drains and ends."""
        sys.stdout.flush()
        os.dup2(self._out, 1)
        self._thread.join(timeout=2.0)


def write_report(path: Path, trace: AclTrace | None) -> None:
    """The router's report: the ACL denial counts (None: not traced)."""
    rep = {"acl": None if trace is None else trace.log.report()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rep, indent=1), encoding="utf-8")


def close_within(session: Any, timeout_s: float = CLOSE_TIMEOUT_S) -> bool:
    """Close ``session`` on a thread of its own and wait at most ``timeout_s``; False (logged)
    if it has not finished by then. A router that is told to stop must stop: a close that
    hangs in zenoh (seen once in CI: a router child still running 15 s after SIGTERM) is left
    behind on a daemon thread, and the entry point ends the process with ``os._exit``."""
    done = threading.Event()

    def _close() -> None:
        try:
            session.close()
        except Exception:  # a failing close is logged, the router still stops
            LOG.exception("router: closing the session failed")
        finally:
            done.set()

    threading.Thread(target=_close, name="router-close", daemon=True).start()
    if done.wait(timeout_s):
        return True
    LOG.warning("router: the session did not close within %.1f s; exiting without it",
                timeout_s)
    return False


def run_router(
    conf: zenoh.Config,
    stop: threading.Event,
    *,
    listen: Sequence[str] = (),
    on_ready: Callable[[zenoh.Session], None] | None = None,
) -> int:
    """Open a router session with ``conf``, wait for ``stop``, close it; 0 on success."""
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        LOG.error("router failed to open on %s: %s", ", ".join(listen) or "config", exc)
        return 1
    try:
        LOG.info("router listening on %s (zid %s)", ", ".join(listen) or "config", session.zid())
        if on_ready is not None:
            on_ready(session)
        stop.wait()
        LOG.info("router stopping")
    finally:
        close_within(session)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``kv2x router``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        cfg = load_config(RouterConfig, cli=args, env=os.environ)
    except ConfigError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=cfg.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    base = None
    if cfg.zenoh_config is not None:
        try:
            base = zenoh.Config.from_file(str(cfg.zenoh_config))
        except (zenoh.ZError, OSError) as exc:
            print(f"{parser.prog}: error: setting 'zenoh_config': --config "
                  f"{str(cfg.zenoh_config)!r}: {exc}", file=sys.stderr)
            return 2
    try:
        conf = make_config(
            "router",
            connect=list(cfg.connect),
            listen=list(cfg.listen),
            multicast_scouting=cfg.multicast_scouting,
            base=base,
        )
    except (ValueError, zenoh.ZError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    listen = list(cfg.listen) or listen_endpoints(conf)  # empty: logged as "config"
    problems = security_of(conf)
    if problems and not cfg.insecure:
        print(f"{parser.prog}: error: setting 'insecure' (not given): this router would be "
              f"insecure ({'; '.join(problems)}); pass --insecure (KV2X_ROUTER_INSECURE=1) to "
              "run it anyway, or --config with mutual TLS and access control (the router.json5 of "
              "kv2x pki init)", file=sys.stderr)
        return 2
    if problems:
        LOG.warning("router: INSECURE mode (--insecure): %s", "; ".join(problems))
    else:
        LOG.info("router security: TLS with client authentication and access control")
    trace = None
    if cfg.log_acl_denials and _json(conf, "access_control/enabled") is True:
        trace = AclTrace()
        zenoh.init_log_from_env_or(ACL_LOG_FILTER)
    try:
        with stop_on_signals() as stop:
            return run_router(conf, stop, listen=listen)
    finally:
        if trace is not None:
            trace.close()
            LOG.info("router: %d ACL denials", trace.log.report()["denied"])
        if cfg.report is not None:
            write_report(cfg.report, trace)


if __name__ == "__main__":
    from agent.runtime.process import exit_now

    exit_now(main())
