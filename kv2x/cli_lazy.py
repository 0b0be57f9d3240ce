"""Subcommands whose modules are imported only when their command is parsed.

``kv2x --help`` lists every command from a table of names and one-line helps; the module that
defines a command's arguments (and imports numpy, zenoh, SUMO ...) is imported when that command
is the one on the command line, or when :meth:`LazySubParsersAction.parser_for` asks for its
parser. The module's ``register(sub)`` then runs against this action as usual: its
``sub.add_parser(name, ...)`` replaces the placeholder parser of ``name``.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence
from typing import Any


class LazySubParsersAction(argparse._SubParsersAction):
    """A subparsers action with placeholders filled in by importing a module on first use."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._modules: dict[str, str] = {}
        self._loading: set[str] = set()
        self.registered_help: dict[str, str | None] = {}
        """The help each loaded module gave its command (tests compare it with the table)."""

    def add_lazy(self, name: str, module: str, help: str) -> None:
        """List ``name`` with ``help``; ``module.register(sub)`` defines it when first used."""
        self.add_parser(name, help=help)
        self._modules[name] = module

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        """As argparse's, except that the module being loaded replaces its placeholders."""
        if name in self._loading:
            self._loading.discard(name)
            self.registered_help[name] = kwargs.pop("help", None)
            kwargs.pop("aliases", None)
            if kwargs.get("prog") is None:
                kwargs["prog"] = f"{self._prog_prefix} {name}"
            parser: argparse.ArgumentParser = self._parser_class(**kwargs)
            self._name_parser_map[name] = parser
            return parser
        return super().add_parser(name, **kwargs)

    def parser_for(self, name: str) -> argparse.ArgumentParser:
        """The complete parser of ``name`` (imports its module the first time)."""
        module = self._modules.get(name)
        if module is not None:
            siblings = [n for n, m in self._modules.items() if m == module]
            for n in siblings:
                del self._modules[n]
            self._loading.update(siblings)
            try:
                importlib.import_module(module).register(self)
            finally:
                missing = sorted(self._loading.intersection(siblings))
                self._loading.difference_update(siblings)
            if missing:
                raise RuntimeError(f"module {module} did not register command(s) {missing}")
        return self._name_parser_map[name]

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        """Load the chosen command's parser, then parse as argparse does."""
        assert isinstance(values, Sequence) and values
        name = str(values[0])
        if name in self._modules:
            self.parser_for(name)
        super().__call__(parser, namespace, values, option_string)
