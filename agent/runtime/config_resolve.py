"""The resolver of the process config models (:mod:`agent.runtime.process_config`): flags,
``KV2X_*``
variables and a TOML/JSON5 file, layered (flags > variables > file > defaults), with every bad
value reported as one :class:`ConfigError` naming the setting and its source; and the way back,
a model to its flags (:func:`config_argv`, for ``kv2x up``'s children) and variables
(:func:`config_env`, for the compose file).

Why not pydantic-settings: it merges its sources (init, env, dotenv, TOML, CLI) into one dict
before it validates, so a validation error cannot say whether the bad value came from a flag,
a variable or the file (pydantic/pydantic-settings issue 538 is open; the per-source validation
of pull request 544 was closed unmerged), and our error style names the source. Our file
layout (top-level keys shared by the client processes, one table per process, an unknown key
or table is an error naming the file), JSON5 files (it reads JSON only), comma-separated list
variables and a ``BaseSettings`` that reads ``os.environ`` whenever a model is built (ours read
the environment only when the CLI passes it) would each need a custom source as well. The
sources here are ~250 lines of pydantic and the standard library.
"""

from __future__ import annotations

import argparse
import functools
import json
import re
import sys
import tomllib
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, Strict, TypeAdapter, ValidationError

from agent.runtime.settings_errors import ConfigError, SettingError

__all__ = [
    "ENV_PREFIX", "FILE_FIELD", "Cli", "ConfigError", "SettingError", "add_config_arguments",
    "changed_fields", "config_argv", "config_env", "env_text", "env_var", "flag_of",
    "load_config", "prefixed_values", "read_config_file", "resolve_or_exit",
]

ENV_PREFIX = "KV2X_"
FILE_FIELD = "config_file"
"""The flag/variable naming the config file (``--config-file``, ``KV2X_CONFIG_FILE``)."""

M = TypeVar("M", bound=BaseModel)


@dataclass(frozen=True)
class Cli:
    """How a field appears on the command line (``Annotated`` metadata of a model field).

    ``flags``: its flag names, the first one used in messages (default ``--<field-name>``);
    ``metavar`` and ``help`` as in argparse (help defaults to the field's docstring).
    """

    flags: tuple[str, ...] = ()
    metavar: str | None = None
    help: str | None = None





def _strip_json5(text: str) -> str:
    """JSON5 subset to JSON: drop ``//`` and ``/* */`` comments and trailing commas (strings
    must be double-quoted, keys quoted)."""
    out: list[str] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append(text[i : j + 1])
            i = j + 1
        elif text.startswith("//", i):
            while i < n and text[i] != "\n":
                i += 1
        elif text.startswith("/*", i):
            end = text.find("*/", i + 2)
            i = n if end < 0 else end + 2
        else:
            out.append(c)
            i += 1
    return re.sub(r",(\s*[}\]])", r"\1", "".join(out))


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML or JSON5/JSON file into a dict; :class:`ConfigError` if unreadable."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        if p.suffix == ".toml":
            data: Any = tomllib.loads(text)
        elif p.suffix in (".json5", ".json"):
            data = json.loads(_strip_json5(text))
        else:
            raise ConfigError(FILE_FIELD, f"file {p}", "suffix must be .toml, .json5 or .json")
    except ConfigError:
        raise
    except (OSError, ValueError) as exc:
        raise ConfigError(FILE_FIELD, f"file {p}", str(exc)) from exc
    if not isinstance(data, dict):
        raise ConfigError(FILE_FIELD, f"file {p}", "top level must be a table/object")
    return data


def _is_sequence_field(annotation: Any) -> bool:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(_is_sequence_field(a) for a in typing.get_args(annotation) if a is not None)
    return origin in (tuple, list)


def _is_bool_field(annotation: Any) -> bool:
    return annotation is bool


def _env_value(model: type[BaseModel], name: str, raw: str) -> Any:
    ann = model.model_fields[name].annotation
    if _is_sequence_field(ann):
        return tuple(x.strip() for x in raw.split(",") if x.strip())
    if _is_bool_field(ann):
        low = raw.strip().lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off", ""):
            return False
        raise ConfigError(name, f"env {env_var(model, name)}={raw!r}", "not a boolean")
    return raw


@functools.cache
def _text_adapter(annotation: Any) -> TypeAdapter[Any]:
    return TypeAdapter(annotation)


def _from_text(model: type[BaseModel], name: str, raw: Any, source: str) -> Any:
    """A flag's or variable's text parsed into the field's type (text has no types: ``"5"``
    for a number is how a number is written there); the strict model then validates it.
    Text-like fields (``strict=False``) and values that are no text pass unchanged."""
    info = model.model_fields[name]
    lax = any(isinstance(m, Strict) and not m.strict for m in info.metadata)
    if lax or not isinstance(raw, str):
        return raw
    try:
        return _text_adapter(info.annotation).validate_python(raw)  # type: ignore[arg-type]
    except ValidationError as exc:
        msg = str(exc.errors()[0]["msg"]).removeprefix("Value error, ")
        raise ConfigError(name, source, f"{msg} (got {raw!r})") from None


def _cli_values(cli: Mapping[str, Any] | argparse.Namespace | None) -> dict[str, Any]:
    if cli is None:
        return {}
    items = vars(cli) if isinstance(cli, argparse.Namespace) else dict(cli)
    return {k: v for k, v in items.items() if v is not None}


def _cli_meta(model: type[BaseModel], name: str) -> Cli:
    for meta in model.model_fields[name].metadata:
        if isinstance(meta, Cli):
            return meta
    return Cli()


def env_var(model: type[BaseModel], name: str) -> str:
    """The environment variable of field ``name`` of ``model``: ``KV2X_<FIELD>``, for the
    router ``KV2X_ROUTER_<FIELD>`` (its ``connect``, ``zenoh_config`` mean other things than
    the clients' of the same deployment)."""
    prefix: str = getattr(model, "env_prefix", ENV_PREFIX)
    return f"{prefix}{name.upper()}"


def flag_of(model: type[BaseModel], name: str) -> str:
    """The (first) command-line flag of field ``name`` of ``model``."""
    flags = _cli_meta(model, name).flags
    return flags[0] if flags else f"--{name.replace('_', '-')}"


#: Table name -> process config model: the tables a config file may hold. Filled by
#: :mod:`agent.runtime.process_config` when it defines its models (this module is below it).
PROCESS_MODELS: dict[str, type[BaseModel]] = {}


def _file_values(
    model: type[BaseModel], data: Mapping[str, Any], file: str | Path, section: str
) -> dict[str, Any]:
    """The settings of ``model`` in a config file (see the module docstring)."""
    known = {n for m in PROCESS_MODELS.values() for n in m.model_fields}
    shared = {
        n for m in PROCESS_MODELS.values() if getattr(m, "shares_top_level", True)
        for n in m.model_fields
    }
    fields = model.model_fields
    values: dict[str, Any] = {}
    for key, value in data.items():
        name = key.replace("-", "_")
        if isinstance(value, dict):
            if name not in PROCESS_MODELS and name != section:
                known_tables = sorted(PROCESS_MODELS)
                raise ConfigError(name, f"file {file}", f"unknown table; known: {known_tables}")
            continue
        if name not in shared:
            what = "router-only setting, put it in [router]" if name in known else "unknown"
            raise ConfigError(name, f"file {file}", f"{what} setting at the top level")
        if name in fields and getattr(model, "shares_top_level", True):
            values[name] = value
    table = data.get(section)
    if isinstance(table, dict):
        for key, value in table.items():
            name = key.replace("-", "_")
            if name not in fields:
                raise ConfigError(name, f"file {file} [{section}]",
                                  f"unknown setting for {section}")
            values[name] = value
    return values


def load_config(
    model: type[M],
    *,
    cli: Mapping[str, Any] | argparse.Namespace | None = None,
    env: Mapping[str, str] | None = None,
    file: str | Path | None = None,
    section: str | None = None,
    checks: Sequence[Callable[[M], object]] = (),
) -> M:
    """Resolve ``model`` from the sources (see the module docstring for the precedence).

    ``cli`` holds the flag values (``None`` = not given; keys outside the model are ignored, so
    an ``argparse.Namespace`` with ``func`` or ``command`` can be passed as is). ``file``
    defaults to ``cli["config_file"]``, then ``env["KV2X_CONFIG_FILE"]``. ``section`` is the
    file table of this process (default: the model name without ``Config``, lower case).
    ``checks`` run on the validated model; a :class:`SettingError` they raise becomes a
    :class:`ConfigError` naming the source of that setting.
    """
    fields = model.model_fields
    env = env or {}
    flags = _cli_values(cli)
    if file is None:
        file = flags.get(FILE_FIELD) or env.get(f"{ENV_PREFIX}{FILE_FIELD.upper()}") or None
    section = section or model.__name__.removesuffix("Config").lower()

    values: dict[str, Any] = {}
    sources: dict[str, str] = {}
    if file is not None:
        for name, value in _file_values(model, read_config_file(file), file, section).items():
            values[name] = value
            sources[name] = f"file {file}"
    for name in fields:
        var = env_var(model, name)
        if var in env:
            sources[name] = f"env {var}={env[var]!r}"
            values[name] = _from_text(model, name, _env_value(model, name, env[var]),
                                      sources[name])
    for name, value in flags.items():
        if name in fields:
            sources[name] = f"flag {flag_of(model, name)}={value!r}"
            value = tuple(value) if isinstance(value, list) else value
            values[name] = _from_text(model, name, value, sources[name])
    try:
        cfg = model.model_validate(values)
    except ValidationError as exc:
        err = exc.errors()[0]
        name = str(err["loc"][0]) if err["loc"] else "?"
        source = sources.get(name, "missing" if err["type"] == "missing" else "default")
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] != "missing" and name in sources:
            msg += f" (got {err['input']!r})"
        raise ConfigError(name, source, msg) from None
    for check in checks:
        try:
            check(cfg)
        except SettingError as exc:
            raise ConfigError(exc.setting, sources.get(exc.setting, "default"), str(exc)) from None
    return cfg


def resolve_or_exit(
    model: type[M],
    cli: Mapping[str, Any] | argparse.Namespace | None,
    env: Mapping[str, str] | None,
    *,
    prog: str,
    file: str | Path | None = None,
    checks: Sequence[Callable[[M], object]] = (),
) -> M:
    """:func:`load_config`, or print ``<prog>: error: ...`` and exit with status 2."""
    try:
        return load_config(model, cli=cli, env=env, file=file, checks=checks)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def add_config_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    model: type[BaseModel],
    *,
    prefix: str = "",
    exclude: Sequence[str] = (),
    config_file: bool = True,
    env_help: bool = True,
) -> None:
    """Add one flag per field of ``model`` (``--latency-ms`` for ``latency_ms``, or the field's
    :class:`Cli` flags), all defaulting to ``None`` so that unset flags do not hide variables
    and file values; plus ``--config-file`` (unless ``config_file`` is false). Sequence fields
    are repeatable flags; booleans ``--x/--no-x``. Help: the field's docstring, its variable
    and default.

    ``prefix`` (e.g. ``"spat-"``) is put before every flag name (``--spat-rate-hz``) and its
    ``_`` form before every dest (``spat_rate_hz``): how ``kv2x up`` offers its children's
    settings (:func:`prefixed_values` reads them back); ``exclude``: fields left out;
    ``env_help``: name the field's variable in the help (not for prefixed flags).
    """
    if config_file:
        parser.add_argument(
            f"--{FILE_FIELD.replace('_', '-')}",
            dest=FILE_FIELD,
            default=None,
            metavar="FILE",
            help=f"TOML or JSON5 settings (or {ENV_PREFIX}{FILE_FIELD.upper()}); flags and "
            f"{ENV_PREFIX}* variables override it",
        )
    dest_prefix = prefix.replace("-", "_")
    for name, info in model.model_fields.items():
        if name in exclude:
            continue
        meta = _cli_meta(model, name)
        flags = meta.flags or (f"--{name.replace('_', '-')}",)
        if prefix:
            flags = tuple(f"--{prefix}{f.removeprefix('--')}" for f in flags)
        default = "required" if info.is_required() else f"default {info.default!r}"
        about = meta.help or " ".join((info.description or "").split())
        where = f"or {env_var(model, name)}; " if env_help and not prefix else ""
        helptext = f"{about} ({where}{default})".lstrip()
        ann = info.annotation
        kw: dict[str, Any] = {"dest": dest_prefix + name, "default": None, "help": helptext}
        if _is_sequence_field(ann):
            parser.add_argument(*flags, action="append", metavar=meta.metavar, **kw)
        elif _is_bool_field(ann):
            parser.add_argument(*flags, action=argparse.BooleanOptionalAction, **kw)
        else:
            choices = typing.get_args(ann) if typing.get_origin(ann) is Literal else None
            parser.add_argument(*flags, metavar=meta.metavar, choices=choices, **kw)


def prefixed_values(
    args: argparse.Namespace | Mapping[str, Any], model: type[BaseModel], prefix: str
) -> dict[str, Any]:
    """The flags of ``model`` added with ``prefix`` (:func:`add_config_arguments`) that were
    given, by field name (text parsed as :func:`load_config` parses flags)."""
    items = vars(args) if isinstance(args, argparse.Namespace) else dict(args)
    dest_prefix = prefix.replace("-", "_")
    out: dict[str, Any] = {}
    for name in model.model_fields:
        value = items.get(dest_prefix + name)
        if value is not None:
            value = tuple(value) if isinstance(value, list) else value
            source = f"flag --{prefix}{flag_of(model, name).removeprefix('--')}={value!r}"
            out[name] = _from_text(model, name, value, source)
    return out


def _text_of(value: Any) -> str:
    return str(value)  # floats: the shortest repr that reads back exactly


def changed_fields(cfg: BaseModel, exclude: Sequence[str] = ()) -> dict[str, Any]:
    """The fields of ``cfg`` whose value is not the model's default (required ones always)."""
    out = {}
    for name, info in type(cfg).model_fields.items():
        if name in exclude:
            continue
        value = getattr(cfg, name)
        if info.is_required() or value != info.get_default(call_default_factory=True):
            out[name] = value
    return out


def config_argv(cfg: BaseModel, exclude: Sequence[str] = ()) -> list[str]:
    """The command line that makes the process resolve ``cfg`` (with no ``KV2X_*`` variable
    and no config file): one flag per field that differs from its default, as generated by
    :func:`add_config_arguments` (repeated for sequences, ``--x``/``--no-x`` for booleans).
    A field set to None over a non-None default has no flag: ValueError."""
    model = type(cfg)
    argv: list[str] = []
    for name, value in changed_fields(cfg, exclude).items():
        flag = flag_of(model, name)
        if value is None:
            raise ValueError(f"{model.__name__}.{name}=None has no flag (default is not None)")
        if isinstance(value, bool):
            argv.append(flag if value else f"--no-{flag.removeprefix('--')}")
        elif isinstance(value, tuple):
            for item in value:
                argv += [flag, _text_of(item)]
        else:
            argv += [flag, _text_of(value)]
    return argv


def config_env(cfg: BaseModel, exclude: Sequence[str] = ()) -> dict[str, str]:
    """The ``KV2X_*`` variables that make the process resolve ``cfg`` (no flags, no file):
    one per field that differs from its default (sequences comma-separated, booleans
    ``true``/``false``)."""
    model = type(cfg)
    env: dict[str, str] = {}
    for name, value in changed_fields(cfg, exclude).items():
        if value is None:
            raise ValueError(f"{model.__name__}.{name}=None has no variable (default is not None)")
        env[env_var(model, name)] = env_text(value)
    return env


def env_text(value: Any) -> str:
    """How a setting's value is written in its ``KV2X_*`` variable."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple):
        return ",".join(_text_of(v) for v in value)
    return _text_of(value)
