"""Experiment mode through the station's own loop (planning.adaptive_loop), 3×4, ε = 0.1, no prior: a reduced
version of `swarm-alloc bench learning --sizes 3x4` (2 truths, 10 candidates instead of 10 truths and 30)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.learning.estimators import make_estimator
from swarm_alloc.learning.protocol import true_matrix
from swarm_alloc.learning.scores import held_out_situations
from swarm_alloc.learning.simulated_operator import SimulatedOperator
from swarm_alloc.planning.adaptive_loop import AdaptiveLoop


@pytest.mark.parametrize("seed", [1, 2])
def test_experiments_from_a_random_prior_reach_the_decisions_by_round_40(seed: int) -> None:
    rng = np.random.default_rng(seed)
    true = true_matrix(rng, 3, 4)
    operator = SimulatedOperator(true, error=0.1, seed=seed)
    estimator = make_estimator("bayes", 3, 4, seed=seed)
    loop = AdaptiveLoop(estimator, operator, mode="experiment", candidates=10,
                        held_out=held_out_situations(3, 4, seed, 100), score_every=40, seed=seed)
    records = loop.run(40)
    assert records[-1].coincidence is not None and records[-1].coincidence >= 0.8
