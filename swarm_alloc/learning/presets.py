"""Preset models: the operator's matrices learned in earlier sessions, and when the answers say one of them is back.

The seed paper's station reacts "by switching between preset models". A *preset* is a game matrix C (m, n) an
earlier session learned for this operator and mission (the store keeps them: ``Store.save_model`` /
``Store.models``). :class:`PresetBank` scores every preset, and the live learner, by how well they explain the
operator's answers, and says when a preset explains them so much better that the station should switch to it.

Error model (the Bayes estimator's, with fixed rates).  A plan X is *acceptable* for C when X is optimal for C
among the plans with its row and column sums, within the indifference band τ (potentials with
u_i + v_j ≥ c_ij − τ off the support, = c_ij on it; τ in units of C scaled to a unit reduced vector, per unit of
work: a relative tolerance, blind to the scale of C).  Then::

    P(good | acceptable) = 1 − ε        P(good | not acceptable) = ε
    P(the operator prefers A to B | Σ C⊙(A − B) ≥ −τ·Σ A) = 1 − ε, else ε          (a comparison, one situation)

so a model's log-likelihood of the answers is ``agreements · ln(1 − ε) + misfits · ln ε``, and the log Bayes
factor of two models is ``(their difference in misfits) · ln((1 − ε)/ε)`` — 2.20 nats per answer at ε = 0.1.
A correction (the operator's own plan X* instead of the shown X) enters as a good :class:`Rating` of X* and a
:class:`Comparison` of X* over X.

What a preset must beat.  Three baselines, the best of them:

- the *live learner*, scored *prequentially*: each answer is predicted by the learner as it was when the plan
  was made (:attr:`Rating.estimate`, and :attr:`Rating.draws` of its posterior if given), so it is not credited
  for fitting answers it has already seen — the score is its marginal likelihood, comparable with a fixed
  preset's. Its probability of a good answer is ε + (1 − 2ε)·v, v its estimate's verdict (0 or 1) or the share
  of its draws accepting the plan, whichever scores the answers better (the estimate: a learner already on a
  preset is not switched to it; the draws: an experiment's plan is a coin toss, not a sure miss);
- the *null model* "nothing shown is acceptable" (what a random direction predicts: a plan's cone is a tiny share
  of the sphere). Without it, when every plan so far was rated bad, every preset that rejects those plans would
  "explain" the answers: bad answers say where the operator is not, not which preset they are;
- *chance*, a fixed preference drawn uniformly: its likelihood averaged over ``chance`` seeded random directions
  (a Monte Carlo marginal likelihood). In few dimensions a plan's cone is a large share of the sphere and a
  preset may fit a dozen answers by luck (at 3 × 4, with a poor live learner, 4 sessions in 40 without this
  baseline, none with it); it costs ``chance`` more graphs per new plan (in high dimension it is ≈ the null).

The *evidence* for preset p is ``ln L(p) − max(ln L(live), ln L(null), ln L(chance))`` in nats. The bank
switches when the best preset's evidence reaches ``threshold_nats + ln P`` for P presets: ``threshold_nats`` = 3
(a Bayes factor of 20, "strong" on Kass & Raftery's scale) plus ln P because the prior mass of "back to an
earlier preference" is split among the P presets (with 20 presets the bar is 6.0 nats: 3 answers better explained
at ε = 0.1). Ties between presets go to the lower index (the store lists the most recent first).

When to ask.  :meth:`PresetBank.at_start`, after each of the session's first ``window`` answers (from the
``first_answers``-th on): do the opening answers fit a preset better than the prior or resumed state the session
started from?  :meth:`PresetBank.returned`, after each later answer: does a preset explain the last ``window``
answers (those since the last switch only: ``since``) better than the live learner — is the operator back to an
earlier preference?  Both return a :class:`PresetSwitch` (shown to the operator: its ``message``) or None.

Switching (the recipe; this module does no I/O and builds no estimator)::

    bank = PresetBank([Preset.of(r) for r in store.models(operator, mission, shape=(m, n))])
    # per good/bad answer, with the learner as it was when the plan was made:
    answers.append(Rating(decision.supply, decision.demand, decision.flows, answer == "good",
                          estimate=decision.estimate, draws=<optional: learner.sample_matrices(32) at plan time>))
    switch = bank.check(answers, live=core.estimate(), since=last_switch)   # last_switch: None until one
    if switch is not None:
        log(switch.message)                                # shown, never silent
        fresh = <build the estimator as the session did, with prior=switch.preset.matrix>
        replay(fresh, switch.answers_in(answers))          # the answers the evidence came from
        <put `fresh` in the decision core>; last_switch = len(answers)

Speed: the acceptability test is a batched Floyd–Warshall on the smaller side's graph (min(m, n) nodes) for
every (answer, model) pair at once — no TP is solved — and a bank remembers the presets' (and chance
directions') verdicts on each plan it has seen, so a call costs the new answers and the live learner's draws
only: at 4 × 10 with 20 presets and 50 answers, ≈ 14 ms of CPU the first time (4 ms without the chance
baseline), then ≈ 1.3 ms per new answer and ≈ 0.5 ms per call on answers already seen.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import logsumexp

from swarm_alloc.errors import InvalidArgumentError, InvalidProblemError
from swarm_alloc.tp.arrays import Floats, Ints
from swarm_alloc.tp.extended import extend_plan

Bools = NDArray[np.bool_]

#: the default flip rate ε of the error model
ERROR = 0.1
#: the default log Bayes factor (nats) a preset needs over the baselines, before the ln P for P presets
THRESHOLD_NATS = 3.0
#: the default fewest answers :meth:`PresetBank.at_start` and :meth:`PresetBank.returned` judge
FIRST_ANSWERS = 8
#: the default number of recent answers :meth:`PresetBank.returned` judges
WINDOW = 20
#: slack, relative to the largest entry of a scaled matrix, below which an arc weight counts as zero (rounding)
NUMERIC_SLACK = 1e-9
#: the default number of seeded random directions whose average likelihood is the chance baseline
CHANCE_DIRECTIONS = 64
#: the seed of those directions (fixed: a bank's verdicts depend on its inputs only)
CHANCE_SEED = 20_240_611
#: plans whose acceptability for every preset a bank remembers
MEMO_PLANS = 65_536
#: elements per temporary array of the batched test (the (answer, model) pairs are taken in chunks below it)
CHUNK_ELEMENTS = 1_000_000


# -- what the bank is given ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Preset:
    """A matrix learned earlier: ``label`` (shown to the operator), ``matrix`` C (m, n), the number of ``answers``
    it was learned from, and ``key`` (the store's model id, or None)."""

    label: str
    matrix: Floats
    answers: int = 0
    key: int | None = None

    def __post_init__(self) -> None:
        c = np.array(self.matrix, dtype=np.float64)
        if c.ndim != 2 or c.shape[0] < 2 or c.shape[1] < 2 or not np.all(np.isfinite(c)):
            raise InvalidProblemError(f"preset {self.label!r}: expected a finite (m, n) matrix with m, n ≥ 2, "
                                      f"got shape {c.shape}")
        c.setflags(write=False)
        object.__setattr__(self, "matrix", c)

    @classmethod
    def of(cls, record: ModelLike) -> Preset:
        """The preset of a stored model (anything with ``label``, ``matrix``, ``answers`` and ``id``)."""
        return cls(label=record.label, matrix=np.asarray(record.matrix), answers=int(record.answers), key=record.id)


class ModelLike(Protocol):
    """What :meth:`Preset.of` reads (the store's ``ModelRecord``)."""

    @property
    def id(self) -> int: ...
    @property
    def label(self) -> str: ...
    @property
    def matrix(self) -> Any: ...
    @property
    def answers(self) -> int: ...


@dataclass(frozen=True, eq=False)
class Rating:
    """The operator's good/bad answer about ``plan`` X (m, n) for the situation ``supply`` a (m,) / ``demand`` b
    (n,), with the live learner as it was when the plan was made: ``estimate`` Ĉ (m, n) (None: the ``live`` given
    to the bank stands in) and, optionally, ``draws`` (K, m, n) of its posterior, whose share accepting the plan is
    its predictive probability (an experiment's plan is a near coin toss by design: the point estimate alone
    would be scored as sure and wrong half the time). Arrays are kept read-only (``estimate`` as (1, m, n))."""

    supply: Ints
    demand: Ints
    plan: Ints
    good: bool
    estimate: Floats | None = None
    draws: Floats | None = None

    def __post_init__(self) -> None:
        x = _plan_array("plan", self.plan)
        a, b = _situation(x.shape, self.supply, self.demand)
        object.__setattr__(self, "plan", x)
        object.__setattr__(self, "supply", a)
        object.__setattr__(self, "demand", b)
        object.__setattr__(self, "good", bool(self.good))
        object.__setattr__(self, "estimate", _estimate("estimate", x.shape, self.estimate, stack=False))
        object.__setattr__(self, "draws", _estimate("draws", x.shape, self.draws, stack=True))


@dataclass(frozen=True, eq=False)
class Comparison:
    """The operator's answer that plan ``preferred`` (m, n) is better than ``other`` (m, n) for one situation;
    ``estimate`` and ``draws`` as in :class:`Rating` (the live learner predicts the preference they hold)."""

    supply: Ints
    demand: Ints
    preferred: Ints
    other: Ints
    estimate: Floats | None = None
    draws: Floats | None = None

    def __post_init__(self) -> None:
        x = _plan_array("preferred", self.preferred)
        y = _plan_array("other", self.other)
        if y.shape != x.shape:
            raise InvalidProblemError(f"other: expected shape {x.shape} (the preferred plan's), got {y.shape}")
        a, b = _situation(x.shape, self.supply, self.demand)
        for name, value in (("preferred", x), ("other", y), ("supply", a), ("demand", b)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "estimate", _estimate("estimate", x.shape, self.estimate, stack=False))
        object.__setattr__(self, "draws", _estimate("draws", x.shape, self.draws, stack=True))


#: one answer the bank scores
Observation = Rating | Comparison


class RatingLike(Protocol):
    """What :func:`from_records` reads (the store's ``RatingRecord``)."""

    @property
    def plan_id(self) -> int: ...
    @property
    def answer(self) -> str: ...
    @property
    def supply(self) -> Any: ...
    @property
    def demand(self) -> Any: ...
    @property
    def flows(self) -> Any: ...


def from_records(records: Iterable[RatingLike], estimates: Mapping[int, ArrayLike] | None = None) -> list[Rating]:
    """The good and bad ratings among stored ones (skip and lost teach nothing), in order; ``estimates`` maps a
    plan id to the estimate it was made with (``{p.id: p.estimate for p in store.plans(ids)}``)."""
    known = estimates or {}
    return [
        Rating(r.supply, r.demand, r.flows, r.answer == "good",
               None if known.get(r.plan_id) is None else np.asarray(known[r.plan_id], dtype=np.float64))
        for r in records
        if r.answer in ("good", "bad")
    ]


# -- what the bank says -------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Fit:
    """How well each model explains ``answers`` answers: log-likelihoods (nats) and misfits (answers it gets
    wrong) of the presets (P,), of the live learner (prequential) and of the null model (its misfits: the good
    ratings; it calls a comparison by a coin); ``chance``: the log marginal likelihood of a fixed preference drawn
    uniformly (−inf when the bank has no chance directions)."""

    answers: int
    presets: Floats
    preset_misfits: Ints
    live: float
    live_misfits: int
    null: float
    null_misfits: int
    chance: float = -math.inf

    @property
    def baseline(self) -> float:
        """The best baseline's log-likelihood: max(live, null, chance)."""
        return max(self.live, self.null, self.chance)

    @property
    def rival(self) -> str:
        """The best baseline, in words."""
        if self.live >= max(self.null, self.chance):
            return "the current estimate"
        return "'every plan is bad'" if self.null >= self.chance else "a random preference"

    @property
    def evidence(self) -> Floats:
        """(P,) each preset's log Bayes factor (nats) over the best baseline."""
        out: Floats = self.presets - self.baseline
        return out


@dataclass(frozen=True, eq=False)
class PresetSwitch:
    """Switch to preset ``index`` (``preset``): its ``evidence_nats`` over the best baseline on the answers
    ``first`` … ``first + count − 1`` (indices into the sequence the bank was given), ``margin_nats`` over the
    runner-up preset (inf with one preset), ``reason`` (``"start"``: the session's first answers; ``"return"``:
    the recent window), and one line for the operator (``message``)."""

    index: int
    preset: Preset
    evidence_nats: float
    margin_nats: float
    first: int
    count: int
    reason: Literal["start", "return"]
    message: str
    fit: Fit = field(repr=False)

    def answers_in(self, answers: Sequence[Observation]) -> Sequence[Observation]:
        """The answers the evidence came from (to replay into the restarted estimator)."""
        return answers[self.first : self.first + self.count]


# -- the bank -----------------------------------------------------------------------------------------------


class PresetBank:
    """Scores presets against the operator's answers (module docstring).

    Args:
        presets: the earlier models, most recent first (ties go to the lower index); all of one shape (m, n).
            May be empty (the bank then never switches).
        error: the flip rate ε of the error model, in (0, 0.5).
        tolerance: the indifference band τ ≥ 0 (units of a unit reduced vector per unit of work).
        threshold_nats: the log Bayes factor a preset needs over the baselines, plus ln P for P presets.
        first_answers: how many first answers :meth:`at_start` judges; also the fewest :meth:`returned` judges.
        window: how many recent answers :meth:`returned` judges (≥ ``first_answers``).
        whole_decision: plans are the field's whole decisions (rows ≤ a, columns ≤ b) on the extended problem
            (``swarm_alloc.planning.whole_decision``): acceptability is judged there, levels of C included.
        chance: how many seeded random directions make the chance baseline (0: none).

    Deterministic: the verdicts depend on the inputs only (a memo of the presets' and chance directions'
    verdicts per plan saves work, nothing else).
    """

    def __init__(
        self,
        presets: Sequence[Preset],
        *,
        error: float = ERROR,
        tolerance: float = 0.0,
        threshold_nats: float = THRESHOLD_NATS,
        first_answers: int = FIRST_ANSWERS,
        window: int = WINDOW,
        whole_decision: bool = False,
        chance: int = CHANCE_DIRECTIONS,
    ) -> None:
        if not 0.0 < error < 0.5:
            raise InvalidArgumentError("error", "a flip rate in (0, 0.5)", error)
        if not tolerance >= 0.0 or not math.isfinite(tolerance):
            raise InvalidArgumentError("tolerance", "a finite number ≥ 0", tolerance)
        if not threshold_nats >= 0.0 or not math.isfinite(threshold_nats):
            raise InvalidArgumentError("threshold_nats", "a finite number ≥ 0", threshold_nats)
        if isinstance(first_answers, bool) or not isinstance(first_answers, int) or first_answers < 1:
            raise InvalidArgumentError("first_answers", "an integer ≥ 1", first_answers)
        if isinstance(window, bool) or not isinstance(window, int) or window < first_answers:
            raise InvalidArgumentError("window", f"an integer ≥ first_answers ({first_answers})", window)
        if isinstance(chance, bool) or not isinstance(chance, int) or chance < 0:
            raise InvalidArgumentError("chance", "a number of random directions ≥ 0", chance)
        self.presets: tuple[Preset, ...] = tuple(presets)
        for k, p in enumerate(self.presets):
            if not isinstance(p, Preset):
                raise InvalidProblemError(f"presets[{k}]: expected a Preset, got {type(p).__name__}")
        shapes = {p.matrix.shape for p in self.presets}
        if len(shapes) > 1:
            raise InvalidProblemError(f"presets: expected matrices of one shape, got {sorted(shapes)}")
        self.shape: tuple[int, int] | None = next(iter(shapes)) if shapes else None
        self.error = float(error)
        self.tolerance = float(tolerance)
        self.threshold_nats = float(threshold_nats)
        self.first_answers = first_answers
        self.window = window
        self.whole_decision = bool(whole_decision)
        self.chance = chance
        self._scaled: Floats | None = None  # the presets' matrices, then the chance directions', scaled
        self._memo: dict[bytes, Bools] = {}
        self._live_memo: weakref.WeakKeyDictionary[Rating | Comparison, tuple[float, float]] = (
            weakref.WeakKeyDictionary())
        if self.presets:
            scaled = self._scale(np.stack([p.matrix for p in self.presets]))
            for k, norm in enumerate(np.abs(scaled).reshape(len(self.presets), -1).max(axis=1)):
                if norm == 0.0:
                    raise InvalidProblemError(f"presets[{k}] ({self.presets[k].label!r}): expected a matrix with a "
                                              "preference (its reduced vector is zero: every plan is optimal)")
            self._scaled = np.concatenate([scaled, self._scale(self._chance_matrices())])

    def _chance_matrices(self) -> Floats:
        """(chance, m, n): seeded directions uniform on the sphere, as matrices (zero first row and column; with
        ``whole_decision``, the whole matrix, whose extension the test sees)."""
        assert self.shape is not None
        m, n = self.shape
        rng = np.random.default_rng(CHANCE_SEED)
        if self.whole_decision:
            out: Floats = rng.normal(size=(self.chance, m, n))
            return out
        out = np.zeros((self.chance, m, n))
        out[:, 1:, 1:] = rng.normal(size=(self.chance, m - 1, n - 1))
        return out

    @property
    def bar_nats(self) -> float:
        """The evidence a preset needs: ``threshold_nats + ln P`` (P presets)."""
        return self.threshold_nats + math.log(max(1, len(self.presets)))

    # -- scoring ----------------------------------------------------------------------------------------------

    def fit(self, answers: Sequence[Observation], live: ArrayLike | None = None) -> Fit:
        """Scores of every preset, the live learner and the null model on ``answers`` (module docstring).

        ``live`` (m, n): the live estimate now, standing in for the ``estimate`` of answers that carry none (an
        error if one does not and ``live`` is None).
        """
        if self.shape is None or self._scaled is None:
            raise InvalidProblemError("presets: the bank has none to score")
        m, n = self.shape
        ratings = [a for a in answers if isinstance(a, Rating)]
        comparisons = [a for a in answers if isinstance(a, Comparison)]
        if len(ratings) + len(comparisons) != len(answers):
            k = next(i for i, a in enumerate(answers) if not isinstance(a, Rating | Comparison))
            got = type(answers[k]).__name__
            raise InvalidProblemError(f"answers[{k}]: expected a Rating or a Comparison, got {got}")
        for k, a in enumerate(answers):
            shape = a.plan.shape if isinstance(a, Rating) else a.preferred.shape
            if shape != (m, n):
                raise InvalidProblemError(f"answers[{k}]: expected plans of shape ({m}, {n}) (the presets'), "
                                          f"got {shape}")
        live_point = _estimate("live", (m, n), live, stack=False)
        p = len(self.presets)
        agree = np.zeros(p + self.chance, dtype=np.int64)
        point: list[Floats] = []  # per answer, 1 if the live estimate predicts it, else 0
        drawn: list[Floats] = []  # per answer, the share of the live learner's draws that predict it (NaN: none)
        null_ll = 0.0
        null_misfits = 0
        l1, l0 = math.log1p(-self.error), math.log(self.error)
        if ratings:
            good = np.array([r.good for r in ratings])
            plans = self._plans(ratings)
            agree += (self._preset_acceptable(plans) == good[:, None]).sum(axis=0)
            by_point, by_draws = self._live_shares(ratings, live_point, lambda d, k: self._acceptable(d, plans[k]))
            point.append(np.where(good, by_point, 1.0 - by_point))
            drawn.append(np.where(good, by_draws, 1.0 - by_draws))
            null_misfits += int(good.sum())  # the null model accepts nothing: every good answer is a misfit
            null_ll += null_misfits * l0 + (len(ratings) - null_misfits) * l1
        if comparisons:
            diff, band = self._gaps(comparisons)  # (Q, m', n') preferred − other, (Q,) the band
            agree += self._consistent(self._scaled[None], diff, band).sum(axis=0)
            by_point, by_draws = self._live_shares(comparisons, live_point,
                                                   lambda d, k: self._consistent(d, diff[k], band[k]))
            point.append(by_point)
            drawn.append(by_draws)
            null_ll += len(comparisons) * math.log(0.5)  # a coin: no misfit counted
        total = len(answers)
        misfits = (total - agree).astype(np.int64)
        ll = agree * l1 + misfits * l0
        # the chance model: a fixed preference drawn uniformly, its likelihood averaged over the seeded directions
        chance = float(logsumexp(ll[p:]) - math.log(self.chance)) if self.chance else -math.inf
        # the live learner's probability of each answer: ε + (1 − 2ε)·(its estimate's verdict, or the share of its
        # draws): the better-scoring of the two over the answers (the draws only if every answer has them)
        predicted = self.error + (1.0 - 2.0 * self.error) * np.concatenate(point)
        by_draws = self.error + (1.0 - 2.0 * self.error) * np.concatenate(drawn)
        if not np.isnan(by_draws).any() and np.log(by_draws).sum() > np.log(predicted).sum():
            predicted = by_draws
        return Fit(
            answers=total,
            presets=ll[:p],
            preset_misfits=misfits[:p],
            live=float(np.log(predicted).sum()),
            live_misfits=int((predicted < 0.5).sum()),
            null=null_ll,
            null_misfits=null_misfits,
            chance=chance,
        )

    def at_start(self, answers: Sequence[Observation], live: ArrayLike | None = None) -> PresetSwitch | None:
        """Whether the session's opening answers fit a preset: judges the first ``window`` of ``answers`` (all of
        them while there are fewer), once there are at least ``first_answers``; the preset they fit best if its
        evidence reaches :attr:`bar_nats`, else None. Call it after each answer until it returns a switch or the
        session has ``window`` answers; from then on, :meth:`returned`."""
        if not self.presets or len(answers) < self.first_answers:
            return None
        return self._decide(answers, 0, min(len(answers), self.window), live, "start")

    def returned(
        self, answers: Sequence[Observation], live: ArrayLike | None = None, *, since: int = 0
    ) -> PresetSwitch | None:
        """Whether the operator is back to a preset: judges the last ``window`` answers of ``answers`` that come
        at or after index ``since`` (pass the answer count at the last switch), at least ``first_answers`` of
        them; None if there are fewer, or if no preset's evidence reaches :attr:`bar_nats`."""
        if isinstance(since, bool) or not isinstance(since, int) or since < 0:
            raise InvalidArgumentError("since", "an answer index ≥ 0", since)
        first = max(since, len(answers) - self.window)
        if not self.presets or len(answers) - first < self.first_answers:
            return None
        return self._decide(answers, first, len(answers) - first, live, "return")

    def check(
        self, answers: Sequence[Observation], live: ArrayLike | None = None, *, since: int | None = None
    ) -> PresetSwitch | None:
        """The one call per answer: before any switch (``since`` None), :meth:`at_start` while there are at most
        ``window`` answers and :meth:`returned` after; after a switch made at answer count ``since``,
        :meth:`returned` on the answers since."""
        if since is None:
            if len(answers) <= self.window:
                return self.at_start(answers, live)
            return self.returned(answers, live)
        return self.returned(answers, live, since=since)

    # -- internals ------------------------------------------------------------------------------------------

    def _decide(
        self, answers: Sequence[Observation], first: int, count: int, live: ArrayLike | None,
        reason: Literal["start", "return"],
    ) -> PresetSwitch | None:
        fit = self.fit(answers[first : first + count], live)
        best = int(np.argmax(fit.presets))  # the first of equals: the most recent
        evidence = float(fit.evidence[best])
        if evidence < self.bar_nats:
            return None
        others = np.delete(fit.presets, best)
        margin = float(fit.presets[best] - others.max()) if others.size else math.inf
        preset = self.presets[best]
        which = f"the first {count}" if reason == "start" else f"the last {count}"
        tail = ("starting from it" if reason == "start"
                else "the operator looks back to it; restarting the estimator from it")
        ties = int((others >= fit.presets[best]).sum())
        tie = f", {ties} other preset{'s' if ties != 1 else ''} as well" if ties else ""
        message = (
            f"preset '{preset.label}' ({preset.answers} answers) explains {which} answers better than {fit.rival} "
            f"by {evidence:.1f} nats (misfits {int(fit.preset_misfits[best])}, the current estimate's "
            f"{fit.live_misfits}{tie}): {tail}"
        )
        return PresetSwitch(best, preset, evidence, margin, first, count, reason, message, fit)

    def _scale(self, values: Floats) -> Floats:
        """(K, m', n'): the matrices in the units of the test — scaled to a unit reduced vector (the extended
        matrix, scaled to unit ‖C‖, with ``whole_decision``); a zero reduced vector stays zero."""
        c = np.asarray(values, dtype=np.float64)
        if self.whole_decision:
            norm = np.sqrt((c * c).sum(axis=(1, 2)))
            out = np.zeros((c.shape[0], c.shape[1] + 1, c.shape[2] + 1))
            out[:, 1:, 1:] = c
        else:
            reduced = c[:, 1:, 1:] - c[:, 1:, :1] - c[:, :1, 1:] + c[:, :1, :1]
            norm = np.sqrt((reduced * reduced).sum(axis=(1, 2)))
            out = c.copy()
        safe = np.where(norm > 0.0, norm, 1.0)
        scaled: Floats = out / safe[:, None, None]
        scaled[norm == 0.0] = 0.0
        return scaled

    def _plans(self, ratings: Sequence[Rating]) -> Ints:
        """(R, m', n') the rated plans in the test's problem (extended with ``whole_decision``)."""
        return np.stack([self._extend(r.plan, r.supply, r.demand) for r in ratings])

    def _extend(self, plan: Ints, supply: Ints, demand: Ints) -> Ints:
        return extend_plan(plan, supply, demand) if self.whole_decision else plan

    def _live_shares(
        self, answers: Sequence[Observation], live: Floats | None, predict: Callable[[Floats, Ints], Bools]
    ) -> tuple[Floats, Floats]:
        """Per answer (R,), whether ``predict(matrices (D, m', n'), the answers' indices (D,))`` holds for the live
        estimate (1.0 or 0.0; its own ``estimate``, else ``live``) and for which share of its ``draws`` (NaN when
        it has none). Remembered per answer that carries its own estimate (it never changes)."""
        point = np.empty(len(answers))
        drawn = np.full(len(answers), np.nan)
        todo: list[int] = []
        for k, a in enumerate(answers):
            known = self._live_memo.get(a) if a.estimate is not None else None
            if known is None:
                todo.append(k)
            else:
                point[k], drawn[k] = known
        if not todo:
            return point, drawn
        stacks: list[Floats] = []
        for k in todo:
            a = answers[k]
            own = a.estimate if a.estimate is not None else live
            if own is None:
                raise InvalidProblemError(f"answers[{k}].estimate: expected the estimate its plan was made with, "
                                          "or a live= matrix")
            stacks.append(own if a.draws is None else np.concatenate([own, a.draws]))
        sizes = np.array([len(d) for d in stacks])
        owner = np.repeat(np.arange(len(todo)), sizes)
        ok = predict(self._scale(np.concatenate(stacks)), np.asarray(todo, dtype=np.int64)[owner]).astype(np.float64)
        first = ok[np.cumsum(sizes) - sizes]  # each stack's first matrix is the estimate, the draws follow
        rest = np.bincount(owner, weights=ok, minlength=len(todo)) - first
        share = np.where(sizes > 1, rest / np.maximum(sizes - 1, 1), np.nan)
        point[todo], drawn[todo] = first, share
        for k, j in zip(todo, range(len(todo)), strict=True):
            if answers[k].estimate is not None:
                self._live_memo[answers[k]] = (float(first[j]), float(share[j]))
        return point, drawn

    def _preset_acceptable(self, plans: Ints) -> Bools:
        """(R, P): plan r acceptable for preset p. Remembered per plan (presets are fixed; only new plans are
        tested), in a memo of at most :data:`MEMO_PLANS` plans (cleared when full)."""
        assert self._scaled is not None
        keys = [x.tobytes() for x in plans]
        new = [k for k, key in enumerate(keys) if key not in self._memo]
        if new:
            if len(self._memo) + len(new) > MEMO_PLANS:
                self._memo.clear()
            fresh = self._acceptable(self._scaled[None], plans[new][:, None])
            for k, row in zip(new, fresh, strict=True):
                row.setflags(write=False)
                self._memo[keys[k]] = row
        return np.stack([self._memo[key] for key in keys])

    def _acceptable(self, values: Floats, plans: Ints) -> Bools:
        """Broadcast (…): plan X acceptable for scaled matrix C (module docstring); shapes (…, m', n') each."""
        return acceptable(values, plans, tolerance=self.tolerance)

    def _gaps(self, comparisons: Sequence[Comparison]) -> tuple[Floats, Floats]:
        """(Q, m', n') preferred − other in the test's problem, and (Q,) the indifference band τ·(units)."""
        diff = np.stack([self._extend(c.preferred, c.supply, c.demand) - self._extend(c.other, c.supply, c.demand)
                         for c in comparisons]).astype(np.float64)
        units = np.array([float(c.preferred.sum()) for c in comparisons])
        return diff, self.tolerance * units

    def _consistent(self, values: Floats, diff: Floats, band: Floats) -> Bools:
        """(Q, K) or (Q,): Σ C⊙(preferred − other) ≥ −band (within rounding); values (1, K, …) against every
        comparison, or (Q, …) one per comparison."""
        if values.ndim == 4:
            gain = np.einsum("qij,kij->qk", diff, values[0])
            scale = np.abs(values[0]).reshape(values.shape[1], -1).max(axis=1)[None, :]
            return np.asarray(gain >= -band[:, None] - NUMERIC_SLACK * scale * np.abs(diff).sum(axis=(1, 2))[:, None])
        gain = np.einsum("qij,qij->q", diff, values)
        scale = np.abs(values).reshape(values.shape[0], -1).max(axis=1)
        return np.asarray(gain >= -band - NUMERIC_SLACK * scale * np.abs(diff).sum(axis=(1, 2)))


def acceptable(values: ArrayLike, plans: ArrayLike, *, tolerance: float = 0.0) -> Bools:
    """Whether each plan X is optimal for C among the plans with its row and column sums, within ``tolerance`` τ.

    ``values`` (…, m, n) and ``plans`` (…, m, n) broadcast against each other; the result has their broadcast
    leading shape. X is acceptable iff potentials exist with u_i + v_j = c_ij where x_ij > 0 and
    u_i + v_j ≥ c_ij − τ elsewhere, i.e. iff the difference-constraint graph has no negative cycle: arcs row i →
    column j of weight τ·[x_ij = 0] − c_ij, and column j → row i of weight c_ij where x_ij > 0. Every cycle
    alternates sides, so the graph is composed onto the smaller side (W_ii' = min_j w_ij + w_ji', min(m, n)
    nodes) and a batched Floyd–Warshall decides it. τ is in the units of ``values`` per unit of work; the
    answer does not change when u_i + v_j is added to C.

    >>> import numpy as np
    >>> c = np.array([[3.0, 1.0], [1.0, 2.0]])
    >>> acceptable(c, np.array([[[1, 0], [0, 1]], [[0, 1], [1, 0]]])).tolist()
    [True, False]
    """
    c = np.asarray(values, dtype=np.float64)
    x = np.asarray(plans)
    if c.ndim < 2 or x.ndim < 2 or c.shape[-2:] != x.shape[-2:]:
        raise InvalidProblemError(f"values, plans: expected (…, m, n) arrays of one (m, n), got {c.shape} and "
                                  f"{x.shape}")
    if c.shape[-2] > c.shape[-1]:  # compose onto the smaller side: the test is symmetric in rows and columns
        c, x = np.swapaxes(c, -1, -2), np.swapaxes(x, -1, -2)
    lead = np.broadcast_shapes(c.shape[:-2], x.shape[:-2])
    m, n = c.shape[-2:]
    cb = np.broadcast_to(c, (*lead, m, n)).reshape(-1, m, n)
    xb = np.broadcast_to(x, (*lead, m, n)).reshape(-1, m, n)
    out = np.ones(cb.shape[0], dtype=bool)
    step = max(1, CHUNK_ELEMENTS // (m * m * n))
    for start in range(0, cb.shape[0], step):
        out[start : start + step] = _no_negative_cycle(cb[start : start + step], xb[start : start + step] > 0,
                                                       tolerance)
    return out.reshape(lead)


def _no_negative_cycle(c: Floats, support: Bools, tolerance: float) -> Bools:
    """(B,) for C (B, m, n) and the plans' supports (B, m, n) (m ≤ n): the row graph has no negative cycle."""
    slack = NUMERIC_SLACK * np.abs(c).max(axis=(1, 2))
    # row i → column j: τ·[x_ij = 0] − c_ij;  column j → row i': c_i'j where x_i'j > 0
    out_arc = -c if tolerance == 0.0 else np.where(support, 0.0, tolerance) - c
    back_arc = np.where(support, c, np.inf)
    # W_ii' = min_j (out_ij + back_i'j), with the rounding slack on every composed arc
    graph = (out_arc[:, :, None, :] + back_arc[:, None, :, :]).min(axis=3) + slack[:, None, None]
    m = c.shape[1]
    for via in range(m):
        graph = np.minimum(graph, graph[:, :, via : via + 1] + graph[:, via : via + 1, :])
    diagonal = graph[:, np.arange(m), np.arange(m)]
    result: Bools = (diagonal >= 0.0).all(axis=1)
    return result


# -- replaying answers into a restarted estimator -----------------------------------------------------------


class Observer(Protocol):
    """An estimator's ``observe`` (and, if it has one, ``observe_comparison``)."""

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None: ...


def replay(estimator: Observer, answers: Iterable[Observation]) -> int:
    """Feed ``answers`` in order into ``estimator`` (ratings by ``observe``; comparisons by its
    ``observe_comparison`` when it has one, else skipped); returns how many it took."""
    taken = 0
    compare = getattr(estimator, "observe_comparison", None)
    for a in answers:
        if isinstance(a, Rating):
            estimator.observe(a.supply, a.demand, a.plan, a.good)
            taken += 1
        elif compare is not None:
            compare(a.supply, a.demand, a.preferred, a.other)
            taken += 1
    return taken


# -- argument checks ----------------------------------------------------------------------------------------


def _plan_array(name: str, value: ArrayLike) -> Ints:
    x = np.asarray(value)
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise InvalidProblemError(f"{name}: expected an (m, n) plan, got shape {x.shape}")
    if not np.all(np.isfinite(x)) or (x < 0).any() or not np.array_equal(x, np.rint(x)):
        raise InvalidProblemError(f"{name}: expected non-negative integer flows")
    out: Ints = x.astype(np.int64)
    out.setflags(write=False)
    return out


def _situation(shape: tuple[int, ...], supply: ArrayLike, demand: ArrayLike) -> tuple[Ints, Ints]:
    out: list[Ints] = []
    for name, value, size in (("supply", supply, shape[0]), ("demand", demand, shape[1])):
        v = np.asarray(value)
        if v.shape != (size,):
            raise InvalidProblemError(f"{name}: expected shape ({size},) (the plan's), got {v.shape}")
        if not np.all(np.isfinite(v)) or (v < 0).any() or not np.array_equal(v, np.rint(v)):
            raise InvalidProblemError(f"{name}: expected non-negative integers")
        w: Ints = v.astype(np.int64)
        w.setflags(write=False)
        out.append(w)
    return out[0], out[1]


def _estimate(name: str, shape: tuple[int, ...], value: ArrayLike | None, *, stack: bool) -> Floats | None:
    """None, or a finite (m, n) matrix (``stack`` False) or stack (K ≥ 1, m, n) of them, as a read-only stack."""
    if value is None:
        return None
    c = np.array(value, dtype=np.float64)
    if not stack and c.shape == shape:
        c = c[None]
    elif not stack or c.ndim != 3 or c.shape[1:] != shape or c.shape[0] < 1:
        what = f"a {tuple(shape)} matrix" if not stack else f"a stack (K ≥ 1, {shape[0]}, {shape[1]}) of matrices"
        raise InvalidProblemError(f"{name}: expected {what}, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise InvalidProblemError(f"{name}: expected finite entries")
    c.setflags(write=False)
    return c


__all__ = [
    "CHANCE_DIRECTIONS",
    "ERROR",
    "FIRST_ANSWERS",
    "THRESHOLD_NATS",
    "WINDOW",
    "Comparison",
    "Fit",
    "Observation",
    "Preset",
    "PresetBank",
    "PresetSwitch",
    "Rating",
    "acceptable",
    "from_records",
    "replay",
]
