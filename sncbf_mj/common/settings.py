"""Nested frozen config dataclasses as plain nested dicts, and back.

    non_default(config)            -> {"filter": {"tier": "margin"}, ...}
    with_overrides(config, {...})  -> a copy with those fields changed (checked by name)

`non_default` is what identifies a config (a job key, a checkpoint's record): it is
unchanged when a field with a default is added to a config class.
"""
from __future__ import annotations

import dataclasses
import typing


def non_default(config) -> dict:
    """The fields of a (nested) config dataclass that differ from its defaults, as a
    nested dict of plain values: what identifies it, unchanged when a field with a
    default is added."""
    out = {}
    default = type(config)()
    for f in dataclasses.fields(config):
        value, base = getattr(config, f.name), getattr(default, f.name)
        if dataclasses.is_dataclass(value) and dataclasses.is_dataclass(base) and type(value) is type(base):
            inner = non_default(value)
            if inner:
                out[f.name] = inner
        elif dataclasses.is_dataclass(value):  # e.g. a route field where the default is None
            out[f.name] = dataclasses.asdict(value)
        elif value != base:
            out[f.name] = value
    return out


def with_overrides(config, overrides: dict, where: str = ""):
    """`config` with the nested `overrides` applied; an unknown key is a ValueError that
    names the known ones."""
    if not isinstance(overrides, dict):
        raise ValueError(f"{where}: overrides must be a dict, got {overrides!r}")
    where = where or type(config).__name__
    names = {f.name: f for f in dataclasses.fields(config)}
    changes = {}
    for key, value in overrides.items():
        if key not in names:
            raise ValueError(f"{where} has no setting {key!r}; it has {sorted(names)}")
        current = getattr(config, key)
        if isinstance(value, dict):
            if current is None:
                current = _field_type(type(config), key)()
            if not dataclasses.is_dataclass(current):
                raise ValueError(f"{where}.{key} is a value, not a group; give a value")
            value = with_overrides(current, value, f"{where}.{key}")
        changes[key] = value
    return dataclasses.replace(config, **changes)


def _field_type(cls, name: str):
    """The dataclass type of an optional field (e.g. `RouteFieldConfig | None`)."""
    hint = typing.get_type_hints(cls)[name]
    for t in typing.get_args(hint) or (hint,):
        if dataclasses.is_dataclass(t):
            return t
    raise ValueError(f"{cls.__name__}.{name} is not a group of settings")
