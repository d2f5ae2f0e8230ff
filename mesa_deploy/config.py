"""Typed config loading: dict/YAML → frozen dataclass, with errors that name source, field and value.

Every user-facing config is a (frozen) dataclass whose field docstrings live in comments beside
the field. :func:`from_mapping` rejects unknown keys and wrong types instead of silently ignoring
them; nested dataclasses and tuples of numbers are supported.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from .errors import ConfigError

T = TypeVar("T")


def _check_value(source: str, field: str, value: Any, tp: Any) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: field '{field}' must be a mapping, got {value!r}")
        return from_mapping(tp, value, source=source, prefix=f"{field}.")
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _check_value(source, field, value, arg)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"{source}: field '{field}' has bad value {value!r} (expected {tp})")
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{source}: field '{field}' = {value!r} is not one of {list(allowed)}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: field '{field}' must be a list, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(
                    f"{source}: field '{field}' needs {len(args)} items, got {len(value)}: {value!r}"
                )
            items = [_check_value(source, f"{field}[{i}]", v, a) for i, (v, a) in enumerate(zip(value, args))]
        else:
            item_tp = args[0] if args else Any
            items = [_check_value(source, f"{field}[{i}]", v, item_tp) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: field '{field}' must be a mapping, got {value!r}")
        return dict(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: field '{field}' must be a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: field '{field}' must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: field '{field}' must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: field '{field}' must be a string, got {value!r}")
        return value
    return value


def from_mapping(
    cls: type[T], data: dict[str, Any] | None, *, source: str = "<config>", prefix: str = ""
) -> T:
    """Build dataclass ``cls`` from ``data``; unknown keys and wrong types raise :class:`ConfigError`.

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class C:
    ...     speed_mps: float = 1.0
    >>> from_mapping(C, {"speed_mps": 2})
    C(speed_mps=2.0)
    """
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping for {cls.__name__}, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{source}: unknown field(s) {[prefix + k for k in unknown]} for {cls.__name__}; "
            f"known: {sorted(fields)}"
        )
    kwargs = {k: _check_value(source, prefix + k, v, hints[k]) for k, v in data.items()}
    try:
        obj = cls(**kwargs)
    except ConfigError as exc:  # a validator of cls (e.g. ScenarioError): make sure the file is named
        if source in str(exc):
            raise
        raise type(exc)(f"{source}: {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    return obj


def not_utf8(exc: UnicodeDecodeError) -> str:
    """Where a file is not UTF-8: ``"byte 0xff at offset 12"``."""
    return f"byte 0x{exc.object[exc.start]:02x} at offset {exc.start}"


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file, turning I/O and syntax problems into :class:`ConfigError` naming the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({not_utf8(exc)})") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {exc}") from exc


def to_dict(obj: Any) -> dict[str, Any]:
    """Dataclass → plain dict (tuples become lists) suitable for YAML/JSON."""

    def conv(v: Any) -> Any:
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v

    return conv(dataclasses.asdict(obj))
