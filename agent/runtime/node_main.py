"""The common tail of every long-running process's ``_run``: settings, logging, the session
warning, the run under signal handling, the error exits and the report (no Zenoh at import).

Exit codes: 2 for bad settings (:class:`agent.runtime.process_config.ConfigError`, one line naming
the
setting) and a refused design (:class:`agent.runtime.design_check.DesignMismatch`); 1 for the run's
own
fatal errors (``fatal``: e.g. a session that cannot open, a plant timeout); else what
``exit_code(report)`` says (0 by default).
"""

from __future__ import annotations

import logging
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, TypeVar

from agent.runtime.process import stop_on_signals, write_json_atomic
from agent.runtime.settings_errors import ConfigError

LOG = logging.getLogger(__name__)


class NodeSettings(Protocol):
    """What the helper reads of a process's settings model."""

    @property
    def log_level(self) -> str: ...
    @property
    def connect(self) -> Any: ...
    @property
    def zenoh_config(self) -> Any: ...


C = TypeVar("C", bound=NodeSettings)


def run_node(
    command: str,
    role: str,
    load: Callable[[], C],
    body: Callable[[C, threading.Event], dict[str, Any]],
    *,
    report_path: Callable[[C], str | Path | None],
    fatal: tuple[type[BaseException], ...] = (),
    exit_code: Callable[[dict[str, Any]], int] | None = None,
) -> int:
    """Run one process ``kv2x <command>`` (``role`` names it in the plaintext warning)."""
    from agent.runtime.design_check import DesignMismatch
    from agent.runtime.session import warn_if_plaintext

    try:
        cfg = load()
    except ConfigError as exc:
        print(f"kv2x {command}: error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=cfg.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    warn_if_plaintext(role, cfg.connect, cfg.zenoh_config)
    try:
        with stop_on_signals() as stop:
            rep = body(cfg, stop)
    except DesignMismatch as exc:
        print(f"kv2x {command}: error: {exc}", file=sys.stderr)
        return 2
    except fatal as exc:
        LOG.error("%s (connect %s): %s", role, cfg.connect, exc)
        return 1
    path = report_path(cfg)
    if path is not None:
        write_json_atomic(path, rep)
    return 0 if exit_code is None else exit_code(rep)


__all__ = ["run_node"]
