"""Parameter overrides on a mission file: dotted field paths (``learning.options.particles``,
``fleet.drones[2].battery_wh``) set in the mission's TOML data, giving a new mission text.

The result is validated by the mission parser itself (:func:`swarm_alloc.mission.parse_mission`), so an
override can only produce a mission the station accepts; a typo in a field name is refused like a typo in the
mission file (unknown keys are errors there).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from typing import Any

_SEGMENT = re.compile(r"([^.\[\]]+)((?:\[\d+\])*)")


from swarm_alloc.errors import OverrideError as OverrideError  # noqa: E402  (defined in errors; importable here)


def split_path(path: str) -> list[str | int]:
    """``"fleet.drones[2].battery_wh"`` → ``["fleet", "drones", 2, "battery_wh"]``; ValueError if malformed."""
    parts: list[str | int] = []
    for piece in path.split("."):
        match = _SEGMENT.fullmatch(piece)
        if match is None:
            raise OverrideError("a dotted field path like learning.options.particles or fleet.drones[0].speed_mps")
        parts.append(match.group(1))
        parts.extend(int(k) for k in re.findall(r"\[(\d+)\]", match.group(2)))
    return parts


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of the TOML ``data`` with each ``path → value`` of ``overrides`` set (in order).

    Missing tables on the way are created (``learning.options.particles`` works without an ``[learning]``
    table); list indices must exist. Raises :class:`OverrideError` naming the problem.
    """
    result: dict[str, Any] = copy.deepcopy(dict(data))
    for path, value in overrides.items():
        parts = split_path(path)
        node: Any = result
        for k, part in enumerate(parts[:-1]):
            nxt = parts[k + 1]
            if isinstance(part, int):
                if not isinstance(node, list) or part >= len(node):
                    raise OverrideError(f"index [{part}] of an existing array")
                node = node[part]
                continue
            if not isinstance(node, dict):
                raise OverrideError(f"{part!r} inside a table")
            if part not in node:
                if isinstance(nxt, int):
                    raise OverrideError(f"an existing array {part!r} to index")
                node[part] = {}
            node = node[part]
        last = parts[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or last >= len(node):
                raise OverrideError(f"index [{last}] of an existing array")
            node[last] = copy.deepcopy(value)
        elif isinstance(node, dict):
            node[last] = copy.deepcopy(value)
        else:
            raise OverrideError(f"{last!r} inside a table")
    return result


def flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables → dotted keys (``{"learning": {"mode": x}}`` → ``{"learning.mode": x}``); leaves kept."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        path = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            flat.update(flatten(value, path))
        else:
            flat[path] = value
    return flat
