"""The errors of settings resolution, without pydantic (so that a process holding resolved
settings can catch them without importing the resolver, :mod:`agent.runtime.config_resolve`,
which re-exports them)."""

from __future__ import annotations

__all__ = ["ConfigError", "SettingError"]


class ConfigError(ValueError):
    """A setting is invalid; ``setting`` names it, ``source`` says where its value came from."""

    def __init__(self, setting: str, source: str, message: str) -> None:
        self.setting = setting
        self.source = source
        super().__init__(f"setting {setting!r} ({source}): {message}")


class SettingError(ValueError):
    """Raised by a ``checks`` callable of :func:`load_config`: ``setting`` is invalid."""

    def __init__(self, setting: str, message: str) -> None:
        self.setting = setting
        super().__init__(message)
