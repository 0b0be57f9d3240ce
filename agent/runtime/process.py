"""Small helpers shared by every long-running process (agent, plant, router, SPaT).

No Zenoh here: signal handling for a clean stop, atomic JSON reports, and the command-line
plumbing every ``kv2x`` subcommand module shares (:class:`Subcommand`).
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line on stderr, exit 2:
    ``<prog>: error: <message> (see <prog> --help)`` (argparse's default prints the usage
    block first). Subparsers made with ``add_subparsers`` are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event set by SIGINT or SIGTERM while the block runs; previous handlers come back after.

    Off the main thread (where Python cannot install handlers) the event is only set by the
    caller.
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        # set from a thread of its own: the handler runs in the main thread between two
        # bytecodes, possibly while that thread holds the event's own lock (inside
        # ``stop.wait()``), where a direct ``stop.set()`` would wait for it forever
        threading.Thread(target=stop.set, name="stop-on-signal", daemon=True).start()

    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, on_signal)
    try:
        yield stop
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def exit_now(code: int) -> NoReturn:
    """End a process that has finished its work (sessions closed, reports written): flush the
    standard streams and the logging handlers, then ``os._exit(code)``.

    Skips the interpreter's teardown of numpy/scipy/numba/OSQP, which costs 0.2-0.6 s of CPU
    per process (measured on the 2-core CI machine; seven children tearing down at once took
    over 1 s), so that ``kv2x up`` can stop every child within its 2 s bound. Used only in the
    ``python -m`` entry points of the processes ``kv2x up`` starts."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def write_json_atomic(path: str | Path, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file and a rename."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1), encoding="utf-8")
    tmp.replace(out)


class InputError(Exception):
    """A bad input found once the settings resolved (e.g. no router at ``--connect``): the
    subcommand prints ``kv2x <name>: error: <message>`` (one line, no traceback) and exits 2.

    ``setting`` names the flag or field concerned."""

    def __init__(self, setting: str, message: str) -> None:
        self.setting = setting
        super().__init__(message)


class SessionOpenError(InputError):
    """No Zenoh session could be opened (router unreachable, refused TLS, ...)."""


def one_line(text: str, limit: int = 300) -> str:
    """``text`` on one line (whitespace runs folded), cut at ``limit`` characters."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


@dataclass(frozen=True)
class Subcommand:
    """A ``kv2x <name>`` subcommand whose module also runs as ``python -m <module>``.

    The module defines how to add its arguments and how to run parsed arguments; this gives it
    ``build_parser`` (standalone parser), ``register`` (``kv2x`` subparser) and ``main``.
    """

    name: str
    description: str
    """The standalone parser's description."""
    help: str
    """The one-line help in ``kv2x --help``."""
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    fast_exit: bool = False
    """``python -m`` ends through :func:`exit_now` (a process ``kv2x up`` starts), not
    ``sys.exit``."""

    def build_parser(self, prog: str | None = None) -> argparse.ArgumentParser:
        """Argument parser of ``kv2x <name>`` (``prog`` defaults to that)."""
        p = ArgumentParser(prog=prog or f"kv2x {self.name}", description=self.description)
        self.add_arguments(p)
        return p

    def register(self, sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
        """Add ``kv2x <name>`` to the CLI."""
        p = sub.add_parser(self.name, help=self.help, description=self.description)
        self.add_arguments(p)
        p.set_defaults(func=self.guarded_run)

    def guarded_run(self, args: argparse.Namespace) -> int:
        """:attr:`run`, with an :class:`InputError` turned into one line on stderr and exit 2."""
        try:
            return self.run(args)
        except InputError as exc:
            print(f"kv2x {self.name}: error: {one_line(str(exc))}", file=sys.stderr)
            return 2

    def main(self, argv: Sequence[str] | None = None) -> int:
        """Entry point of ``python -m <module>``: parse ``argv`` and run."""
        return self.guarded_run(self.build_parser().parse_args(argv))

    def entry_points(self, module_name: str, *, run_module: str | None = None) -> EntryPoints:
        """The module's ``build_parser``, ``register`` and ``main``, as the last statement of
        the module: ``build_parser, register, main = COMMAND.entry_points(__name__)``.

        Under ``python -m <module>`` (``module_name`` is ``"__main__"``) this instead runs
        :meth:`main` on ``sys.argv`` and ends the process with its code (:attr:`fast_exit`).
        ``run_module`` names the module whose ``COMMAND`` runs then, imported under its own
        name (so its classes are the ones other modules compare with).
        """
        if module_name == "__main__":
            command = self
            if run_module is not None:
                command = importlib.import_module(run_module).COMMAND
            code = command.main()
            if command.fast_exit:
                exit_now(code)
            sys.exit(code)
        return self.build_parser, self.register, self.main


EntryPoints = tuple[
    Callable[..., argparse.ArgumentParser], Callable[..., None], Callable[..., int]
]
"""``build_parser``, ``register`` and ``main`` of a :class:`Subcommand` module."""


class Absence:
    """A peer that must stay present (the plant, for agents and aggregator).

    :meth:`update` says the peer is gone once it has been seen and then stayed absent for
    ``grace_s`` [s, monotonic clock] while absences count.
    """

    def __init__(self, grace_s: float) -> None:
        self.grace_s = grace_s
        self.seen = False
        self._since: float | None = None

    def restart(self) -> None:
        """Forget a running absence (e.g. after a reconnection: tokens come back late)."""
        self._since = None

    def update(self, present: bool, counting: bool = True) -> bool:
        """Record presence now; True when the peer is gone. ``counting=False`` (no link)
        restarts the absence instead of letting it run."""
        self.seen |= present
        if not (counting and self.seen and not present):
            self._since = None
            return False
        now = time.monotonic()
        if self._since is None:
            self._since = now
        return now - self._since >= self.grace_s
