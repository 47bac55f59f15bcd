"""Typed configuration: dataclasses filled from YAML presets and ``key=value`` overrides.

A preset is a YAML mapping whose keys mirror a dataclass tree (the shipped ones live in
``unimax/presets``). Every key is checked: an unknown key, a value of the wrong type, or a
string outside a field's ``Literal`` choices raises :class:`ConfigError` naming the full
dotted key, the allowed values and the file it came from, so a typo never silently falls
back to a default. A choice is therefore a ``Literal`` field, never a ``str`` checked later.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")

# Presets ship inside the package (``pyproject.toml`` package data), so a plain
# ``pip install .`` finds them from any working directory.
PRESET_DIR = Path(__file__).resolve().parent / "presets"


class ConfigError(ValueError):
    """A configuration key or value that does not fit the schema."""


def _did_you_mean(word: str, choices: list[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest choice, or "" — typos are the usual cause."""
    close = difflib.get_close_matches(word, choices, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _coerce(value: Any, annotation: Any, key: str, source: str) -> Any:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: '{key}' must be a mapping, got {type(value).__name__}")
        return _build(annotation, value, key, source)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key, source)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if errors else f"{source}: bad value for '{key}'")
    if origin is typing.Literal:
        if value not in args:
            hint = _did_you_mean(str(value), [str(a) for a in args])
            raise ConfigError(f"{source}: '{key}' must be one of {list(args)}, got {value!r}{hint}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: '{key}' must be a list, got {value!r}")
        inner = args[0] if args else Any
        items = [_coerce(v, inner, f"{key}[{i}]", source) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: '{key}' must be a mapping, got {value!r}")
        return dict(value)
    if annotation is Any:
        return value
    if annotation is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{source}: '{key}' must be a boolean, got {value!r}")
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            raise ConfigError(f"{source}: '{key}' must be an integer, got {value!r}")
        try:
            return int(value)
        except ValueError:
            raise ConfigError(f"{source}: '{key}' must be an integer, got {value!r}") from None
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise ConfigError(f"{source}: '{key}' must be a number, got {value!r}")
        try:
            return float(value)
        except ValueError:
            raise ConfigError(f"{source}: '{key}' must be a number, got {value!r}") from None
    if annotation is str:
        if not isinstance(value, (str, int, float)) or isinstance(value, bool):
            raise ConfigError(f"{source}: '{key}' must be a string, got {value!r}")
        return str(value)
    return value


def _build(cls: type[T], data: dict[str, Any], prefix: str, source: str) -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in fields:
            hint = _did_you_mean(name, list(fields))
            raise ConfigError(f"{source}: unknown key '{key}'{hint}; valid keys: {sorted(fields)}")
        kwargs[name] = _coerce(value, hints[name], key, source)
    return cls(**kwargs)


def _merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def parse_overrides(overrides: list[str]) -> dict[str, Any]:
    """Turn ``["a.b=1", "c=x"]`` into a nested dict; values are parsed as YAML scalars."""
    tree: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override '{item}' must look like key=value")
        key, raw = item.split("=", 1)
        node = tree
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = yaml.safe_load(raw) if raw != "" else ""
    return tree


def flag_overrides(args: Any, mapping: dict[str, str]) -> list[str]:
    """``key=value`` overrides for the command-line flags that were given (``mapping``: flag → config key)."""
    return [f"{key}={getattr(args, flag)}" for flag, key in mapping.items() if getattr(args, flag, None) is not None]


def preset_names() -> list[str]:
    """The presets shipped with the package, by name."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def resolve_preset(name_or_path: str | Path) -> Path:
    """A YAML path as given, else the preset of that name shipped in ``unimax/presets``."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") and path.exists():
        return path
    candidate = PRESET_DIR / f"{name_or_path}.yaml"
    if candidate.exists():
        return candidate
    raise ConfigError(f"no preset '{name_or_path}' (looked for {candidate}); presets: {preset_names()}")


def read_yaml_file(path: str | Path, error: type[Exception] = ConfigError) -> Any:
    """``yaml.safe_load`` of a file; a syntax error becomes ``error`` naming the file, line and column."""
    try:
        with open(path) as f:
            return yaml.safe_load(f)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise error(f"{path}: not valid YAML{where} ({getattr(err, 'problem', None) or type(err).__name__})") from None


def load_yaml_mapping(path: Path) -> dict[str, Any]:
    data = read_yaml_file(path) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data


def load_config(cls: type[T], preset: str | Path | None = None, overrides: list[str] | None = None) -> T:
    """Build ``cls`` from an optional preset file and ``key=value`` overrides."""
    data: dict[str, Any] = {}
    source = "defaults"
    if preset is not None:
        path = resolve_preset(preset)
        data = load_yaml_mapping(path)
        source = str(path)
    result = _build(cls, data, "", source)
    if overrides:
        merged = _merge(to_dict(result), parse_overrides(overrides))
        result = _build(cls, merged, "", "command line")
    return result


def to_dict(cfg: Any) -> dict[str, Any]:
    return dataclasses.asdict(cfg)
