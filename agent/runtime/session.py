"""Zenoh session helpers shared by every client process (agent, plant, SPaT broadcaster,
aggregator): the session config from ``--connect`` and ``--zenoh-config``, the config check of
the client settings, and the plain-TCP warning."""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from agent.runtime.settings_errors import SettingError

if TYPE_CHECKING:
    from agent.runtime.process_config import ProcessConfig

LOG = logging.getLogger("kv2x.session")

__all__ = ["load_zenoh_config", "session_config", "warn_if_plaintext", "zenoh_config_loads"]


def load_zenoh_config(path: str | os.PathLike[str] | None, flag: str = "--zenoh-config") -> Any:
    """``zenoh.Config.from_file(path)`` (None for None); a ValueError naming ``flag`` and the
    path if the file is missing or not a valid zenoh config."""
    if path is None:
        return None
    import zenoh

    try:
        return zenoh.Config.from_file(str(path))
    except (zenoh.ZError, OSError) as exc:
        raise ValueError(f"{flag} {str(path)!r}: {exc}") from exc



def session_config(
    connect: Sequence[str], zenoh_config: str | os.PathLike[str] | None = None,
    batch_bytes: int | None = None,
) -> Any:
    """The client session config of a kv2x process (agent, plant, SPaT).

    Without ``zenoh_config``: :func:`agent.runtime.zenoh_config.make_config` with ``connect``. With
    it: the file is the base (TLS certificates, ACL identity, ...), ``connect`` (if not empty)
    replaces its connect endpoints, the mode is ``client`` and multicast/gossip scouting are off.
    ``batch_bytes``: the session's batch and receive-buffer size (``make_config``; None:
    zenoh's, or the file's).
    """
    from agent.runtime.zenoh_config import make_config

    return make_config("client", connect=list(connect), base=load_zenoh_config(zenoh_config),
                       batch_bytes=batch_bytes)



def zenoh_config_loads(cfg: ProcessConfig) -> None:
    """Config check of the client processes: the ``zenoh_config`` file loads as a zenoh config
    and gives a session config with the ``connect`` endpoints (SettingError otherwise)."""
    if cfg.zenoh_config is not None:
        try:
            session_config(cfg.connect, str(cfg.zenoh_config))
        except ValueError as exc:
            raise SettingError("zenoh_config", str(exc)) from None



def warn_if_plaintext(
    role: str, connect: Sequence[str], zenoh_config: str | os.PathLike[str] | None
) -> bool:
    """Log a warning (and return True) if the client's links are plain TCP, without TLS: the
    ``connect`` endpoints, or the zenoh config file's when ``connect`` is empty."""
    endpoints = list(connect)
    if not endpoints and zenoh_config is not None:
        import json

        import zenoh

        try:
            raw = json.loads(load_zenoh_config(zenoh_config).get_json("connect/endpoints"))
            endpoints = [str(e) for e in raw] if isinstance(raw, list) else []
        except (ValueError, TypeError, zenoh.ZError):
            endpoints = []
    plain = [e for e in endpoints if not e.startswith(("tls/", "quic/"))]
    if plain:
        LOG.warning("%s: INSECURE: connecting over %s without TLS (no certificate); use "
                    "--zenoh-config with the identity's config of kv2x pki init and tls/ "
                    "endpoints", role, ", ".join(plain))
    return bool(plain)
