"""TOML text → a schema of msgspec Structs, every problem one :class:`~swarm_alloc.errors.InputFileError`.

msgspec checks the types, the bounds (``msgspec.Meta``) and the keys (``forbid_unknown_fields``) and reports
the first problem as, e.g., ``Expected `float`, got `str` - at `$.classes[0].hold_s```. :func:`convert` turns
that into ``InputFileError(path, "classes[0].hold_s", "a finite number", "10s")``: the dotted field, what the
schema expects there in words (both bounds, the known keys of a table, the choices of a ``Literal``) and the
value the file has there. Used for mission files (:mod:`swarm_alloc.mission.parser`) and study files
(:mod:`swarm_alloc.study.spec`).
"""

from __future__ import annotations

import math
import re
import tomllib
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

import msgspec
from msgspec import Meta, UnsetType

from swarm_alloc.errors import InputFileError

T = TypeVar("T")

#: a bound this large only says "finite" (see ``schema.FLOAT_MAX``); it is not written in messages
_HUGE = 1e300
_LOCATION = re.compile(r"^(?P<message>.*?)(?: - at `\$(?P<at>[^`]*)`)?$", re.DOTALL)
_STEP = re.compile(r"\.([^.\[]+)|\[(\d+|\.\.\.)\]")
_NAMED = re.compile(r"^Object (?P<what>contains unknown|missing required) field `(?P<key>[^`]*)`")


def read_toml(text: str, path: str) -> dict[str, Any]:
    """The TOML ``text`` as Python data; InputFileError ``"<path>: expected valid TOML (…)"`` if it is not."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputFileError(path, "", f"valid TOML ({error})") from None


def convert(data: Mapping[str, Any], schema: type[T], path: str) -> T:
    """``data`` (from :func:`read_toml`) as the Struct ``schema``; the first problem raises one InputFileError
    naming ``path``, the dotted field, what was expected and what the file has."""
    try:
        return msgspec.convert(data, schema)
    except msgspec.ValidationError as error:
        raise explain(error, schema, data, path) from None


def explain(error: msgspec.ValidationError, schema: Any, data: Any, path: str) -> InputFileError:
    """msgspec's ``error`` on ``data`` converted to ``schema``, as an InputFileError of the file ``path``."""
    match = _LOCATION.match(str(error))
    message = match.group("message") if match else str(error)
    at = (match.group("at") if match else None) or ""
    kind, value, names = _walk(schema, data, at)
    named = _NAMED.match(message)
    if named:
        key = named.group("key")
        table = _narrow(kind, value)
        field_name = _join([*names, key])
        if named.group("what") == "contains unknown":
            known = ", ".join(_fields(table)) if _is_struct(table) else ""
            return InputFileError(path, field_name, f"a known key (one of {known})" if known else "no keys here", key)
        wanted = _words(_fields(table).get(key, Any) if _is_struct(table) else Any, "bounds")
        required = wanted[:-1] + ", required)" if wanted.endswith(")") else wanted + " (required)"
        return InputFileError(path, field_name, required)
    field_name = _join(names)
    if isinstance(value, float) and not math.isfinite(value):
        return InputFileError(path, field_name, _words(_narrow(kind, value), "type"), value)
    if message.startswith("Expected") and ", got `" in message:
        return InputFileError(path, field_name, _words(kind, "type"), value)
    if message.startswith(("Expected", "Invalid enum value")):  # out of bounds: of the member the value is
        return InputFileError(path, field_name, _words(_narrow(kind, value), "bounds"), value)
    return InputFileError(path, field_name, message[:1].lower() + message[1:], value)


# --------------------------------------------------------------------------------------------- the path


def _walk(schema: Any, data: Any, at: str) -> tuple[Any, Any, list[str]]:
    """Follow msgspec's location ``at`` (``.fleet.drones[2].battery_wh``) through the schema and the data:
    (the type there, the value there or None, the dotted names)."""
    kind, value = schema, data
    names: list[str] = []
    for key, index in _STEP.findall(at):
        kind = _narrow(kind, value)
        if key:
            kind = _fields(kind).get(key, Any) if _is_struct(kind) else Any
            value = value.get(key) if isinstance(value, Mapping) else None
            names.append(key)
        elif index == "...":  # a value of a dict: msgspec does not say which key, the first that fails it is
            value_type = _item_type(kind, dict)
            key = _first_failing(value_type, value)
            kind, value = value_type, value.get(key) if isinstance(value, Mapping) else None
            names.append(key)
        else:
            kind = _item_type(kind, list)
            k = int(index)
            value = value[k] if isinstance(value, list) and k < len(value) else None
            if names:
                names[-1] += f"[{k}]"
            else:
                names.append(f"[{k}]")
    return kind, value, names


def _join(names: list[str]) -> str:
    return ".".join(names)


def _first_failing(kind: Any, table: Any) -> str:
    for key, item in table.items() if isinstance(table, Mapping) else ():
        try:
            msgspec.convert(item, kind)
        except msgspec.ValidationError:
            return str(key)
    return "..."


def _is_union(kind: Any) -> bool:
    return get_origin(kind) in (Union, types.UnionType)


def _givable(members: tuple[Any, ...]) -> list[Any]:
    """The members of a union a file can give (a TOML file has no null, and UNSET is a key left out)."""
    return [m for m in members if m not in (UnsetType, type(None))]


def _strip(kind: Any) -> tuple[Any, list[Meta]]:
    """The type under ``Annotated`` and under unions of one givable member, and the Meta met on the way."""
    metas: list[Meta] = []
    while True:
        if get_origin(kind) is typing.Annotated:
            kind, *extra = get_args(kind)
            metas += [m for m in extra if isinstance(m, Meta)]
        elif _is_union(kind) and len(_givable(get_args(kind))) == 1:
            kind = _givable(get_args(kind))[0]
        else:
            return kind, metas


def _members(kind: Any) -> list[Any]:
    """The givable members of a union; [kind] for any other type."""
    base = _strip(kind)[0]
    return _givable(get_args(base)) if _is_union(base) else [kind]


def _narrow(kind: Any, value: Any) -> Any:
    """The member of a union that fits ``value``'s shape (a table, an array, a scalar); ``kind`` if no union."""
    members = _members(kind)
    if len(members) == 1:
        return kind
    for member in members:
        base = _strip(member)[0]
        container = get_origin(base) or base
        if isinstance(value, Mapping) and (_is_struct(base) or container is dict):
            return member
        if isinstance(value, list) and container in (list, tuple):
            return member
    return members[0]


def _is_struct(kind: Any) -> bool:
    base = _strip(kind)[0]
    return isinstance(base, type) and issubclass(base, msgspec.Struct)


def _fields(kind: Any) -> dict[str, Any]:
    """A Struct's keys as the file spells them → their types, in declaration order."""
    cls = _strip(kind)[0]
    hints = typing.get_type_hints(cls, include_extras=True)
    return {encoded: hints[name] for name, encoded in zip(cls.__struct_fields__, cls.__struct_encode_fields__,
                                                           strict=True)}


def _item_type(kind: Any, container: type) -> Any:
    base = _strip(_narrow(kind, [] if container is list else {}))[0]
    args = get_args(base)
    if not args:
        return Any
    return args[-1] if container is dict else args[0]


# --------------------------------------------------------------------------------------------- the words


def _bounds(metas: list[Meta]) -> str:
    """``in [0, 1]``, ``> 0``, ``>= 0``, ``<= 100``, or "" (bounds that only say "finite" are left out)."""
    lo = hi = None
    lo_open = False
    for meta in metas:
        if meta.ge is not None and abs(meta.ge) < _HUGE:
            lo = meta.ge
        if meta.gt is not None and abs(meta.gt) < _HUGE:
            lo, lo_open = meta.gt, True
        if meta.le is not None and abs(meta.le) < _HUGE:
            hi = meta.le
    left = "(" if lo_open else "["
    if lo is not None and hi is not None:
        return f"in {left}{lo:g}, {hi:g}]"
    if lo is not None:
        return f"> {lo:g}" if lo_open else f">= {lo:g}"
    if hi is not None:
        return f"<= {hi:g}"
    return ""


def _words(kind: Any, why: Literal["type", "bounds"]) -> str:
    """What a value of ``kind`` is, in words: for a wrong type (``why="type"``) or a value out of bounds.

    A ``Meta(description=…)`` is added in parentheses (``a number > 0 (s of mission time)``); a
    ``Meta(extra={"expected": …})`` is said instead for a wrong type (a union that reads better in one phrase).
    """
    base, metas = _strip(kind)
    phrase = next((m.extra["expected"] for m in metas if m.extra and "expected" in m.extra), None)
    description = next((m.description for m in metas if m.description), None)
    if phrase is not None and why == "type":
        return str(phrase)
    if _is_union(base):
        words = " or ".join(_words(m, "type") for m in _givable(get_args(base)))
    else:
        words = _type_words(base, metas, why)
    return f"{words} ({description})" if description else words


def _type_words(base: Any, metas: list[Meta], why: Literal["type", "bounds"]) -> str:
    bounds = _bounds(metas) if why == "bounds" else ""
    if base is float:  # a missing number of no bounds is "a number (required)"
        return f"a number {bounds}" if bounds else "a number" if why == "bounds" else "a finite number"
    if base is int:
        return ("an integer " + bounds).strip()
    if base is bool:
        return "true or false"
    if base is str:
        empty_ok = all(m.min_length is None for m in metas)
        return "a string" if empty_ok or why == "type" else "a non-empty string"
    if get_origin(base) is Literal:
        return "one of " + ", ".join(f'"{v}"' if isinstance(v, str) else repr(v) for v in get_args(base))
    if _is_struct(base) or get_origin(base) is dict or base is dict:
        return "a table"
    if get_origin(base) in (list, tuple) or base in (list, tuple):
        items = _plural(get_args(base)[0]) if get_args(base) else ""
        non_empty = why == "bounds" and any((m.min_length or 0) > 0 for m in metas)
        return ("a non-empty array" if non_empty else "an array") + (f" of {items}" if items else "")
    return "a value"


def _plural(kind: Any) -> str:
    base = _strip(kind)[0]
    if _is_struct(base):
        return "tables"
    names = {float: "numbers", int: "integers", str: "strings", bool: "booleans"}
    if base in names:
        return names[base]
    if get_origin(base) in (list, tuple):
        return "arrays"
    return ""
