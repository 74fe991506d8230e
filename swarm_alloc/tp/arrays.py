"""The array types every layer shares: whole units as int64, values as float64, and a situation {a, b}.

A situation is the TP's row and column sums: supply a (m,) — units of each task class — and demand b (n,) —
units each drone can take. ``SupplyDemand`` is the pair as the core computes it; ``SupplyDemandLike`` what a
caller may pass (anything ``numpy.asarray`` takes).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Ints = NDArray[np.int64]
Floats = NDArray[np.float64]
#: a situation {a, b}: supply a (m,) and demand b (n,), whole units
SupplyDemand = tuple[Ints, Ints]
#: a situation as a caller may give it
SupplyDemandLike = tuple[ArrayLike, ArrayLike]
