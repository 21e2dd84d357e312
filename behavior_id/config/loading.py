"""Strict loading of TOML files into frozen, validated dataclasses.

Unlike highway-env's open config dicts, an unknown key, a wrong type or a bad value is an error
whose one-line message names the file, the key and the value.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message is one line."""


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file.

    Args:
        path: The file.

    Returns:
        Its contents.

    Raises:
        ConfigError: If the file is missing, a folder, unreadable or is not valid UTF-8 TOML.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder, not a file")
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        with path.open("rb") as handle:
            data = tomllib.load(handle)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: invalid TOML: {error}") from error
    except UnicodeDecodeError as error:
        raise ConfigError(f"{path}: invalid TOML: not UTF-8 text ({error.reason} at byte "
                          f"{error.start})") from error
    except OSError as error:
        raise ConfigError(f"{path}: cannot read: {error.strerror}") from error
    return data


def _type_name(tp: Any) -> str:
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _coerce(tp: Any, value: Any, where: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert it (lists become tuples)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        for option in typing.get_args(tp):
            try:
                return _coerce(option, value, where)
            except ConfigError:
                continue
        raise ConfigError(f"{where} = {value!r}: expected {_type_name(tp)}")
    if origin is tuple:
        (item, *_rest) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {value!r}: expected a list of {_type_name(item)}")
        return tuple(_coerce(item, v, f"{where}[{i}]") for i, v in enumerate(value))
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} = {value!r}: expected a table")
        return dict(value)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} = {value!r}: expected a table")
        return build(tp, value, where)
    if tp is type(None):
        raise ConfigError(f"{where} = {value!r}: expected nothing")
    if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if tp in (int, bool, str) and type(value) is tp:
        return value
    raise ConfigError(f"{where} = {value!r}: expected {_type_name(tp)}")


def _key(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _at(where: str, message: str) -> str:
    return f"{where}: {message}" if where else message


def build_from_file(cls: type[T], path: str | Path, data: Mapping[str, Any]) -> T:
    """Build ``cls`` from the parsed contents of the file ``path``; messages start with the path.

    Raises:
        ConfigError: As :func:`build`, prefixed with the file name.
    """
    try:
        return build(cls, data)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from error


def build(cls: type[T], data: Mapping[str, Any], where: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a mapping, rejecting unknown keys.

    Args:
        cls: A dataclass whose ``__post_init__`` validates values.
        data: The mapping, e.g. a TOML table.
        where: Dotted key path of the mapping inside its file, for messages.

    Returns:
        The instance.

    Raises:
        ConfigError: On an unknown or missing key, a wrong type or an invalid value.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    hints = typing.get_type_hints(cls)
    for key in data:
        if key not in fields:
            raise ConfigError(_at(where, f"unknown key {key!r} (allowed: {', '.join(fields)})"))
    for name, field in fields.items():
        required = (field.default is dataclasses.MISSING
                    and field.default_factory is dataclasses.MISSING)
        if required and name not in data:
            raise ConfigError(_at(where, f"missing key {name!r}"))
    kwargs = {key: _coerce(hints[key], value, _key(where, key)) for key, value in data.items()}
    try:
        return cls(**kwargs)
    except ValueError as error:
        raise ConfigError(_at(where, str(error))) from error
