"""Values beyond the accepted range are refused by name and range (an InvalidProblemError), never an overflow
warning and a wrong "infeasible"; values at its edge solve to the optimum."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from swarm_alloc import solve_transport
from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp.problem import MAX_VALUE

SUPPLY, DEMAND = [1, 1], [1, 1]


@pytest.mark.parametrize(
    ("value", "options", "says"),
    [
        ([[1.7e308, 1.0], [1.0, -1.7e308]], {},
         r"value\[0, 0\]: expected a number in \[-1e\+15, 1e\+15\], got 1.7e\+308"),
        ([[1.0, 1.0], [1.0, -1.7e308]], {}, r"value\[1, 1\]: .* got -1.7e\+308"),
        ([[1.0, 2e15], [1.0, 1.0]], {}, r"value\[0, 1\]: expected a number in"),
        ([[1.0, 2.0], [3.0, 4.0]], {"unserved_value": 1e300}, r"unserved_value: expected a number in"),
        ([[1.0, 2.0], [3.0, 4.0]], {"unmet_value": [0.0, -1e16]}, r"unmet_value\[1\]: expected a number in"),
        ([[1.0, 2.0], [3.0, 4.0]], {"unmet_value": np.float64(-1.7e308)}, r"unmet_value: expected a number in"),
    ],
)
@pytest.mark.parametrize("method", ["auto", "network-simplex", "highs", "fictitious-play"])
def test_values_out_of_range_are_refused_by_name_and_range(value: list[list[float]], options: dict[str, object],
                                                           says: str, method: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning on the way
        with pytest.raises(InvalidProblemError, match=says):
            solve_transport(value, SUPPLY, [2, 1] if "unserved" in str(options) else DEMAND, method=method,
                            **options)  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["auto", "network-simplex", "highs"])
def test_values_at_the_edge_of_the_range_solve_to_the_optimum(method: str) -> None:
    edge = [[MAX_VALUE, 1.0], [1.0, -MAX_VALUE]]
    for maximize, value, best in ((True, edge, [[0, 1], [1, 0]]), (False, edge, [[1, 0], [0, 1]]),
                                  (False, [[MAX_VALUE, 1.0], [1.0, MAX_VALUE]], [[0, 1], [1, 0]])):
        plan = solve_transport(value, SUPPLY, DEMAND, maximize=maximize, method=method)
        assert plan.flows.tolist() == best and plan.exact, (maximize, value, plan.flows)
