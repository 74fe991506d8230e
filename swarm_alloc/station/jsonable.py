"""numpy → JSON, written once: the store, the replay report, the browser console and the studies all use it.

The core packages (tp, learning, planning, mission) hand out numpy arrays and scalars; whatever writes JSON
(the application layer) turns them into plain values here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["jsonable"]


def jsonable(value: Any, *, finite: bool = False) -> Any:
    """``value`` as plain JSON data, recursively: numpy arrays → (nested) lists, numpy scalars → ``int`` /
    ``float`` / ``bool``, tuples → lists, mapping keys → ``str``.

    ``finite=True`` also turns NaN and ±inf into None (strict JSON, what a browser parses); without it they
    stay floats, which Python's ``json`` writes as ``NaN`` / ``Infinity`` and reads back as they were.

    It also serves as ``json.dumps(..., default=jsonable)``: json then passes it only the values it cannot encode
    itself (numpy's), and the rest of the walk stays in json's C encoder. Anything else that JSON has no form
    for raises TypeError, as json.dumps would.

    >>> jsonable({"x": np.arange(3), 2: (np.float64(0.5), np.bool_(True)), "gap": float("nan")}, finite=True)
    {'x': [0, 1, 2], '2': [0.5, True], 'gap': None}
    """
    if value is None or isinstance(value, str | bool | int):
        return value
    if isinstance(value, float):  # np.float64 included: it is a float
        return float(value) if not finite or math.isfinite(value) else None
    if isinstance(value, np.ndarray):
        listed = value.tolist()
        if value.dtype.kind in "biu" or (not finite and value.dtype.kind != "O"):
            return listed  # already plain Python (NaN stays a float unless finite is asked for)
        if value.dtype.kind == "f" and bool(np.isfinite(value).all()):
            return listed
        return jsonable(listed, finite=finite)
    if isinstance(value, np.generic):
        return jsonable(value.item(), finite=finite)
    if isinstance(value, Mapping):
        return {str(k): jsonable(v, finite=finite) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v, finite=finite) for v in value]
    raise TypeError(f"not JSON-serializable: {type(value).__name__}")
