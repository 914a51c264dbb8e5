"""Set any field of a nested frozen config by its dotted path: ``mpc.costs.human_collision.weight=2``.

The configs of this package are frozen dataclasses that nest other dataclasses and mappings (the
planner's cost terms are a mapping name -> config). :func:`apply_overrides` takes ``KEY=VALUE``
strings (the CLI's repeatable ``--set``) and :func:`apply_values` a ``{KEY: value}`` dict, and
returns a new config built with :func:`dataclasses.replace`, so each changed config checks itself
in ``__post_init__``. All changes are made before any config is rebuilt, so their order never
matters (``alpha`` and ``calibrations`` can be set together).

Values are parsed to the field's annotated type: ``int``, ``float``, ``bool`` (``true``/``false``,
``yes``/``no``, ``1``/``0``), ``str``, ``X | None`` (``none`` or ``null`` for None) and tuples
(comma-separated, brackets optional: ``-1.2,0.9,0.85``). A key names a field of a dataclass or an
entry of a mapping; a mapping that defines ``default_entry(key)`` (the cost terms) adds a missing
entry with its defaults. Errors name the key, the value and what was expected.

A config class may refuse some of its keys: a class attribute ``NOT_SETTABLE``, a mapping from a
dotted path relative to the class (``"mpc.time.dt"``, or a whole section) to the reason, refuses
every key under it wherever the class is nested (a field derived from another, one its user never
reads). So the library, every CLI and every nesting refuse the same keys with the same reason.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

T = TypeVar("T")

_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")
_NONE = ("none", "null")


class _Text(str):
    """A value given as text (from ``KEY=VALUE``): parsed to the field's type, even for ``str``."""


def parse_override(item: str) -> tuple[str, str]:
    """Split ``KEY=VALUE`` into its key and its value text.

    Raises:
        ValueError: when there is no ``=`` or the key is empty or malformed.
    """
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ValueError(f"override {item!r}: expected KEY=VALUE with a dotted KEY, e.g. mpc.mppi.seed=3")
    return key, value.strip()


def apply_overrides(config: T, items: Sequence[str]) -> T:
    """``config`` with every ``KEY=VALUE`` of ``items`` applied (a later item wins on the same key).

    Raises:
        ValueError: for a malformed item, an unknown key, a value that does not parse to the field's
            type, or one the config rejects; the message names the key and the value.
    """
    values: dict[str, Any] = {}
    for item in items:
        key, text = parse_override(item)
        values[key] = _Text(text)
    return apply_values(config, values)


def apply_values(config: T, values: Mapping[str, Any]) -> T:
    """``config`` with each dotted key of ``values`` set (text is parsed, other values checked).

    Raises:
        ValueError: as :func:`apply_overrides`.
    """
    tree: dict[str, Any] = {}
    for key, value in values.items():
        node = tree
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ValueError(f"{key}: {'.'.join(parts[: depth + 1])} is set as a value and as a section")
            node = child
        if isinstance(node.get(parts[-1]), dict):
            raise ValueError(f"{key}: set as a value and as a section")
        node[parts[-1]] = (key, value)
    return _rebuild(config, tree, "")


def apply_flags(config: T, flags: Mapping[str, Any], overrides: Sequence[str] = ()) -> T:
    """A CLI's config: its sugar flags first (a flag left at ``None`` keeps the field), then every ``--set``.

    Args:
        config: the defaults (a frozen dataclass).
        flags: dotted key -> the value of a shorthand flag (e.g. ``--particles`` ->
            ``"mpc.mppi.num_particles"``), ``None`` where the flag was not given.
        overrides: ``KEY=VALUE`` texts of ``--set``, applied last so they win.

    Raises:
        ValueError: for an unknown key or a bad value (named).
    """
    given = {key: value for key, value in flags.items() if value is not None}
    return apply_overrides(apply_values(config, given), overrides)


def _rebuild(obj: Any, tree: dict[str, Any], prefix: str) -> Any:
    """``obj`` (a dataclass or a mapping) with the changes of ``tree`` (name -> subtree or leaf)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _rebuild_dataclass(obj, tree, prefix)
    if isinstance(obj, Mapping):
        return _rebuild_mapping(obj, tree, prefix)
    name = prefix.rstrip(".")
    key = _leaf_keys(tree)[0]
    raise ValueError(f"{key}: {name} is a value ({type(obj).__name__}), not a section")


def _unknown(key: str, owner: str, known: Sequence[str]) -> ValueError:
    name = key.rsplit(".", 1)[-1]
    close = [k for k in known if k.startswith(name)] or difflib.get_close_matches(name, known, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ValueError(f"unknown key {key!r}: {owner} has no {name!r} (known: {', '.join(known)}){hint}")


def _refuse_not_settable(cls: type, tree: dict[str, Any], prefix: str) -> None:
    """Raise for a key of ``tree`` under one of ``cls.NOT_SETTABLE`` (see the module docstring)."""
    refused: Mapping[str, str] = getattr(cls, "NOT_SETTABLE", {})
    for key in _leaf_keys(tree) if refused else ():
        relative = key[len(prefix) :]
        for path, why in refused.items():
            if relative == path or relative.startswith(path + "."):
                raise ValueError(f"{key}: {cls.__name__}.{path} cannot be set: {why}")


def _rebuild_dataclass(obj: Any, tree: dict[str, Any], prefix: str) -> Any:
    cls = type(obj)
    _refuse_not_settable(cls, tree, prefix)
    names = [f.name for f in dataclasses.fields(obj) if f.init]
    hints = typing.get_type_hints(cls)
    changes: dict[str, Any] = {}
    for name, sub in tree.items():
        if name not in names:
            raise _unknown(prefix + name, cls.__name__, names)
        current = getattr(obj, name)
        if isinstance(sub, dict):
            changes[name] = _rebuild(current, sub, f"{prefix}{name}.")
        else:
            changes[name] = _leaf(current, hints.get(name, Any), *sub)
    try:
        return dataclasses.replace(obj, **changes)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{', '.join(_leaf_keys(tree))}: {err}") from None


def _leaf_keys(tree: dict[str, Any]) -> list[str]:
    """The full keys of every change under ``tree``."""
    keys: list[str] = []
    for sub in tree.values():
        keys += _leaf_keys(sub) if isinstance(sub, dict) else [sub[0]]
    return keys


def _rebuild_mapping(obj: Mapping[str, Any], tree: dict[str, Any], prefix: str) -> Any:
    entries = dict(obj)
    for name, sub in tree.items():
        if name not in entries:
            try:
                entries[name] = obj.default_entry(name)  # type: ignore[attr-defined]
            except (AttributeError, KeyError):
                owner = prefix.rstrip(".") or "the mapping"
                raise _unknown(prefix + name, owner, list(entries)) from None
        if isinstance(sub, dict):
            entries[name] = _rebuild(entries[name], sub, f"{prefix}{name}.")
        else:
            entries[name] = _leaf(entries[name], type(entries[name]), *sub)
    return type(obj)(entries)  # type: ignore[call-arg]


def _leaf(current: Any, hint: Any, key: str, value: Any) -> Any:
    """The new value of field ``key`` (annotated ``hint``), from ``value``."""
    if dataclasses.is_dataclass(current) or isinstance(current, Mapping):
        raise ValueError(f"{key}: a section, not a value; set one of its fields (e.g. {key}.weight=...)")
    try:
        return _coerce(value, hint)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{key}={value!r}: {err}") from None


def _coerce(value: Any, hint: Any) -> Any:
    """``value`` as the type ``hint`` (text parsed; other values checked)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return str(value) if isinstance(value, _Text) else value
    if origin in (typing.Union, types.UnionType):
        return _coerce_union(value, args)
    if origin is tuple or hint is tuple:
        return _coerce_tuple(value, args)
    if hint is bool:
        return _coerce_bool(value)
    if hint in (int, float):
        return _coerce_number(value, hint)
    if hint is str:
        if not isinstance(value, str):
            raise TypeError(f"expected text (got {type(value).__name__})")
        return str(value)
    raise TypeError(f"fields of type {hint!r} cannot be set from the command line")


def _coerce_union(value: Any, args: tuple[Any, ...]) -> Any:
    options = [a for a in args if a is not type(None)]
    if value is None or (isinstance(value, _Text) and value.lower() in _NONE and type(None) in args):
        if type(None) not in args:
            raise ValueError("None is not allowed here")
        return None
    errors = []
    for option in options:
        try:
            return _coerce(value, option)
        except (TypeError, ValueError) as err:
            errors.append(str(err))
    raise ValueError(" or ".join(errors) + (" (or none)" if type(None) in args else ""))


def _coerce_tuple(value: Any, args: tuple[Any, ...]) -> tuple[Any, ...]:
    if isinstance(value, _Text):
        text = value.strip()
        if text[:1] in "[(" and text[-1:] in "])":
            text = text[1:-1]
        items: list[Any] = [_Text(t.strip()) for t in text.split(",") if t.strip()]
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise TypeError(f"expected a comma-separated list (got {type(value).__name__})")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_coerce(v, args[0]) for v in items)
    if args and len(items) != len(args):
        raise ValueError(f"expected {len(args)} comma-separated values (got {len(items)})")
    return tuple(_coerce(v, a) for v, a in zip(items, args, strict=True)) if args else tuple(items)


def _coerce_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, _Text) and value.lower() in _TRUE + _FALSE:
        return value.lower() in _TRUE
    raise ValueError(f"expected true or false (got {value!r})")


def _coerce_number(value: Any, kind: type) -> Any:
    if isinstance(value, bool):
        raise TypeError(f"expected {kind.__name__} (got a bool)")
    if isinstance(value, _Text):
        try:
            return kind(value)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise ValueError(f"expected {what} (got {str(value)!r})") from None
    if kind is int and isinstance(value, int):
        return value
    if kind is float and isinstance(value, (int, float)):
        return float(value)
    raise TypeError(f"expected {kind.__name__} (got {type(value).__name__})")
