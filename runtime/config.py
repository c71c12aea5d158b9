"""Validated configuration: defaults in code < TOML file < ``--set key=value``.

A configuration is a (nested) dataclass. Each field may declare bounds and a
unit in its metadata with :func:`param`::

    @dataclass
    class MpcParams:
        omega: float = param(6.68, unit="1/s", gt=0.0)

:func:`load_config` reads a TOML file into it; an unknown key, a wrong type
or an out-of-range value raises ConfigError naming the key and the file.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
import types
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from typing import Any, TypeVar

from protocol.checks import finite_number, in_range, one_of
from protocol.errors import ConfigError, InputError

T = TypeVar("T")


def param(default: Any = MISSING, *, unit: str = "", gt: float | None = None,
          ge: float | None = None, lt: float | None = None, le: float | None = None,
          choices: tuple[Any, ...] | None = None, doc: str = "",
          default_factory: Any = MISSING) -> Any:
    """A dataclass field with bounds, unit and documentation in its metadata."""
    metadata = {"unit": unit, "gt": gt, "ge": ge, "lt": lt, "le": le,
                "choices": choices, "doc": doc}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=metadata)
    return field(default=default, metadata=metadata)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, key: str, source: str) -> Any:
    """Check ``value`` against the annotation ``tp``; return it converted."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key, source)
            except ConfigError as exc:
                errors.append(f"as {_type_name(arg)}: {exc.detail}")
        raise ConfigError(f"wrong type {type(value).__name__} ({'; '.join(errors)})", field=key,
                          source=source)
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"must be a list, got {type(value).__name__}", field=key,
                              source=source)
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"must have {len(args)} items, got {len(value)}",
                                  field=key, source=source)
            return tuple(_coerce(v, a, f"{key}[{i}]", source)
                         for i, (v, a) in enumerate(zip(value, args, strict=True)))
        item = args[0] if args else Any
        out = [_coerce(v, item, f"{key}[{i}]", source) for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"must be true or false, got {value!r}", field=key, source=source)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"must be an integer, got {value!r}", field=key, source=source)
        return value
    if tp is float:
        return finite_number(value, key, error=ConfigError, source=source)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"must be a string, got {value!r}", field=key, source=source)
        return value
    if is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError("must be a table", field=key, source=source)
        return _build(tp, value, key, source)  # type: ignore[arg-type]
    raise ConfigError(f"unsupported type {_type_name(tp)}", field=key, source=source)


def _check_bounds(value: Any, meta: typing.Mapping[str, Any], key: str, source: str) -> None:
    choices = meta.get("choices")
    if choices is not None:
        one_of(value, choices, key, error=ConfigError, source=source)
    if not isinstance(value, int | float) or isinstance(value, bool):
        return
    in_range(value, key, gt=meta.get("gt"), ge=meta.get("ge"), lt=meta.get("lt"),
             le=meta.get("le"), unit=meta.get("unit") or "", error=ConfigError, source=source)


def _build(cls: type[T], table: dict[str, Any], prefix: str, source: str) -> T:
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    for key in table:
        if key not in known:
            full = f"{prefix}.{key}" if prefix else key
            raise ConfigError("unknown key", field=full, source=source)
    kwargs: dict[str, Any] = {}
    for name, f in known.items():
        full = f"{prefix}.{name}" if prefix else name
        if name in table:
            value = _coerce(table[name], hints[name], full, source)
        elif is_dataclass(hints[name]) and f.default is MISSING:
            value = _build(hints[name], {}, full, source)  # type: ignore[arg-type]
        else:
            continue
        _check_bounds(value, f.metadata, full, source)
        kwargs[name] = value
    try:
        out = cls(**kwargs)
    except InputError as exc:  # a check in __post_init__ (reading another file, say)
        raise _within(exc, prefix, source) from None
    except (TypeError, ValueError) as exc:  # a plain message: it names no field of its own
        raise ConfigError(str(exc), field=prefix, source=source) from None
    validate = getattr(out, "validate", None)
    if callable(validate):
        try:
            validate()
        except ConfigError as exc:
            raise _within(exc, prefix, source) from None
    return out


def _within(exc: InputError, prefix: str, source: str) -> ConfigError:
    """The error ``exc`` of the table at ``prefix``, named within the whole file ``source``.

    An error that names its own source (another file the table refers to, as a
    capability file) keeps it and its field in the message, under ``prefix``.
    """
    if exc.source and exc.source != source:
        where = f"{exc.field}: " if exc.field else ""
        return ConfigError(f"{exc.source}: {where}{exc.detail}", field=prefix, source=source)
    field = f"{prefix}.{exc.field}" if prefix and exc.field else exc.field or prefix
    return ConfigError(exc.detail, field=field, source=source)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``key.path=value`` where value is a TOML value (bare words are strings)."""
    if "=" not in text:
        raise ConfigError(f"expected key=value, got {text!r}", source="--set")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"empty key in {text!r}", source="--set")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key, value


def _merge(table: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = table
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError("is not a table", field=part, source="--set")
        node = child
    node[parts[-1]] = value


def load_config(cls: type[T], path: str | os.PathLike[str] | None = None,
                overrides: typing.Iterable[str] = ()) -> T:
    """Build ``cls`` from its defaults, then the TOML file, then ``--set`` overrides."""
    table: dict[str, Any] = {}
    source = "defaults"
    if path is not None:
        source = os.fspath(path)
        try:
            with open(source, "rb") as handle:
                table = tomllib.load(handle)
        except FileNotFoundError:
            raise ConfigError("no such file", source=source) from None
        except OSError as exc:
            raise ConfigError(f"cannot read ({exc.strerror})", source=source) from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"not valid TOML ({exc})", source=source) from None
    _build(cls, table, "", source)  # the file alone must be valid, naming the file
    if overrides:
        for text in overrides:
            key, value = parse_override(text)
            _merge(table, key, value)
        return _build(cls, table, "", f"{source} + --set")
    return _build(cls, table, "", source)


def to_table(config: Any) -> dict[str, Any]:
    """The configuration as a plain (TOML/JSON-friendly) nested dict."""
    return dataclasses.asdict(config)


__all__ = ["ConfigError", "dataclass", "load_config", "param", "parse_override", "to_table"]
