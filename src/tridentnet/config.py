"""Typed configuration: frozen dataclasses ↔ plain dicts ↔ YAML, with dotted-key overrides.

A configuration is a tree of frozen dataclasses whose fields are annotated with simple types (``int``,
``float``, ``bool``, ``str``, ``Literal[...]``, ``X | None``, ``tuple[T, ...]`` and nested dataclasses). Each
dataclass validates itself in ``__post_init__`` and raises :class:`ConfigError` with a precise message.

>>> cfg = from_dict(TrainConfig, yaml.safe_load(text))          # unknown keys → ConfigError("train.lrr: ...")
>>> cfg = apply_overrides(cfg, ["train.epochs=3", "model.num_modes=6"])
>>> dump_yaml(cfg)                                              # resolved config, round-trips through from_dict

The module knows nothing about TridentNet; the model and training parts define the dataclasses.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.io import atomic_write_text

T = TypeVar("T")


class ConfigError(TridentnetError):
    """A configuration value or key that is wrong; the message names the full dotted key."""


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _coerce(tp: Any, value: Any, key: str) -> Any:
    """Return ``value`` converted to the annotated type ``tp`` or raise ConfigError naming ``key``."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a mapping (section {tp.__name__}), got {value!r}")
        return _from_mapping(tp, value, key)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{key}: {value!r} matches none of {_type_name(tp)}")
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{key}: {value!r} is not one of {', '.join(repr(a) for a in allowed)}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if isinstance(value, str) or not isinstance(value, Iterable):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        items = list(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{key}[{i}]") for i, v in enumerate(items))
        if len(items) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} items, got {len(items)}")
        return tuple(_coerce(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, items, strict=True)))
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise ConfigError(f"{key}: expected a finite number, got {value!r}")
            return float(value)
        raise ConfigError(f"{key}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{key}: expected a string, got {value!r}")
    raise ConfigError(f"{key}: unsupported field type {_type_name(tp)}")  # pragma: no cover - programming error


def _from_mapping(cls: type[T], data: Mapping[str, Any], prefix: str) -> T:
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else str(name)
        if name not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(f"{key}: unknown key (known keys of {prefix or 'the top level'}: {known})")
        kwargs[name] = _coerce(hints[name], value, key)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        if prefix and not str(exc).startswith(prefix + "."):
            raise ConfigError(f"{prefix}.{exc}") from None
        raise


def from_dict(cls: type[T], data: Mapping[str, Any] | None) -> T:
    """Build the dataclass ``cls`` from a nested mapping; missing keys take their defaults.

    Raises:
        ConfigError: an unknown key (named by its full dotted path), a value of the wrong type, or a value
            that the dataclass's own validation rejects.
    """
    return _from_mapping(cls, data or {}, "")


def to_dict(cfg: Any) -> dict[str, Any]:
    """The dataclass tree as nested dicts of primitives (tuples become lists), ready for YAML or a checkpoint."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v

    return conv(cfg)


class DuplicateKeyError(yaml.YAMLError):
    """A key given twice in one YAML mapping (PyYAML would silently keep the last)."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key repeated in one mapping."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                line = key_node.start_mark.line + 1
                raise DuplicateKeyError(f"key {key!r} is given twice in one section (line {line})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_yaml(cls: type[T], path: str | Path) -> T:
    """Read a YAML file into ``cls``; file and syntax errors become InputFileError naming the file."""
    p = Path(path)
    try:
        data = yaml.load(p.read_text(encoding="utf-8"), Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except DuplicateKeyError as exc:
        raise InputFileError(p, str(exc)) from None
    except FileNotFoundError:
        raise InputFileError(p, "config file not found") from None
    except IsADirectoryError:
        raise InputFileError(p, "is a folder, not a config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(p, f"cannot read config file ({exc})") from None
    except yaml.YAMLError as exc:
        raise InputFileError(p, f"not valid YAML ({str(exc).splitlines()[0]})") from None
    if data is not None and not isinstance(data, Mapping):
        raise InputFileError(p, "a config file must hold a mapping of sections")
    try:
        return from_dict(cls, data)
    except ConfigError as exc:
        raise InputFileError(p, str(exc)) from None


def dump_yaml(cfg: Any, path: str | Path | None = None) -> str:
    """The config as YAML text (keys in field order); also written atomically to ``path`` when given."""
    text = yaml.safe_dump(to_dict(cfg), sort_keys=False, default_flow_style=None)
    if path is not None:
        atomic_write_text(path, text)
    return text


def _field_type(cls: type, dotted: str) -> Any:
    tp: Any = cls
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if not dataclasses.is_dataclass(tp):
            raise ConfigError(f"{dotted}: {'.'.join(parts[:i])} is a value, not a section")
        hints = _hints(tp)
        if part not in hints:
            where = ".".join(parts[:i]) or "the top level"
            raise ConfigError(f"{dotted}: unknown key (known keys of {where}: {', '.join(sorted(hints))})")
        tp = hints[part]
    return tp


def parse_override(cls: type, item: str) -> tuple[str, Any]:
    """Parse one ``a.b=value`` override against the dataclass ``cls``; the value is read as YAML.

    Returns:
        (dotted key, value) where the value is YAML-parsed (``3`` → int, ``1e-3`` → float, ``[32, 64]`` → list,
        ``null`` → None, ``true`` → bool); type coercion happens when the tree is rebuilt.
    """
    if "=" not in item:
        raise ConfigError(f"override {item!r}: expected key=value, e.g. train.epochs=3")
    key, raw = item.split("=", 1)
    key = key.strip()
    tp = _field_type(cls, key)
    if dataclasses.is_dataclass(tp):
        raise ConfigError(f"{key}: is a section; set one of its keys, e.g. {key}.{dataclasses.fields(tp)[0].name}=...")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    # YAML reads 1e-3 as a string (no dot); let floats written that way through.
    if isinstance(value, str) and _accepts(tp, float):
        with contextlib.suppress(ValueError):
            value = float(value)
    if (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and _accepts(tp, str)
        and not _accepts(tp, float)
    ):
        value = raw.strip()
    return key, value


def _accepts(tp: Any, simple: type) -> bool:
    if tp is simple:
        return True
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return any(_accepts(a, simple) for a in typing.get_args(tp))
    return False


def apply_overrides(cfg: T, overrides: Iterable[str]) -> T:
    """Return a new config with each ``a.b=value`` applied, coerced to the field's type and re-validated."""
    data = to_dict(cfg)
    result = cfg
    for item in overrides:
        key, value = parse_override(type(cfg), item)
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node[part]
        node[parts[-1]] = value
        try:
            result = from_dict(type(cfg), data)
        except ConfigError as exc:
            raise ConfigError(f"override {item}: {exc}") from None
    return result


def replace_in(cfg: T, **sections: Any) -> T:
    """``dataclasses.replace`` for nested sections: ``replace_in(cfg, train={"epochs": 2})``."""
    changes = {}
    for name, values in sections.items():
        changes[name] = dataclasses.replace(getattr(cfg, name), **values)
    return dataclasses.replace(cfg, **changes)
