"""Statistics for judging the paper's claims (SPEC section 6) from per-trial summaries.

Every claim is decided from two samples of per-seed numbers, ``a`` (the condition the claim
is about) and ``b`` (its reference), with the sign convention ``difference = mean(a) - mean(b)``.
The tests are the textbook ones (Welch's t, Mann-Whitney U, TOST) delegated to scipy where
scipy has them, so a reader can check any number with one scipy call.

A claim is judged by :func:`verdict`; its rules are spelled out in that docstring and nowhere
else. The thresholds are parameters with the defaults below; equivalence and non-inferiority
margins have no default because they are in the metric's own units (deaths, energy) and must
be chosen per metric, before looking at the data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import stats as sps

ALPHA = 0.05
"""Significance level for every test and verdict unless the caller passes another."""

CONFIDENCE = 0.95
"""Coverage of reported intervals (SPEC section 6: "mean with a 95 % interval")."""

PERMUTATIONS = 100_000
"""Resamples of a permutation test where the exact test would enumerate more arrangements."""
PERMUTATION_SEED = 0
"""Seed of those resamples, fixed so that a report rebuilds from its data byte for byte."""

Sample = Sequence[float] | np.ndarray
"""Per-trial values of one metric in one condition, one value per seed."""

Alternative = Literal["two-sided", "less", "greater"]
TestName = Literal["welch", "mannwhitney"]
Claim = Literal["greater", "less", "equivalent", "not less", "not greater"]
Outcome = Literal["reproduced", "not reproduced", "inconclusive"]

_ALTERNATIVES = ("two-sided", "less", "greater")
_TESTS = ("welch", "mannwhitney")
_CLAIMS = ("greater", "less", "equivalent", "not less", "not greater")


# --- results ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Interval:
    """A sample mean with its Student-t confidence interval.

    With a single value there is no spread to estimate, so ``sd``, ``low`` and ``high`` are
    NaN rather than a zero-width interval that would pretend to certainty; ``degenerate``
    flags that case.
    """

    mean: float
    low: float
    high: float
    n: int
    sd: float
    confidence: float = CONFIDENCE

    @property
    def degenerate(self) -> bool:
        return self.n < 2


@dataclass(frozen=True)
class DifferenceInterval:
    """Welch-Satterthwaite confidence interval of ``mean(a) - mean(b)``."""

    difference: float
    low: float
    high: float
    se: float
    df: float
    n_a: int
    n_b: int
    confidence: float = CONFIDENCE


@dataclass(frozen=True)
class Comparison:
    """One two-sample test, with an effect size so a p-value is never read alone.

    ``alternative`` is the alternative hypothesis about ``mean(a) - mean(b)`` (or, for
    Mann-Whitney, about ``a`` tending to exceed ``b``): "two-sided", "less", "greater", or
    "equivalence" for TOST. For margin tests the null difference is ``-margin`` or
    ``+margin`` as described by the function that built it. ``effect_size`` is Cohen's d
    (pooled SD) for t-tests and the rank-biserial correlation for Mann-Whitney; both are
    positive when ``a`` is larger.
    """

    test: str
    alternative: str
    statistic: float
    p_value: float
    mean_diff: float
    effect_size: float
    effect_name: str
    n_a: int
    n_b: int
    margin: float | None = None

    def significant(self, alpha: float = ALPHA) -> bool:
        """True when ``p_value < alpha``; a NaN p-value is never significant."""
        return bool(self.p_value < alpha)


@dataclass(frozen=True)
class Verdict:
    """The outcome of one claim, the rule that fired, and the tests behind it."""

    claim: str
    outcome: Outcome
    reason: str
    evidence: tuple[Comparison, ...]
    alpha: float


# --- input checks -------------------------------------------------------------------------


def _sample(values: Sample, name: str, min_n: int = 2) -> np.ndarray:
    """A 1-D float array of finite values, or a one-line ValueError saying what is wrong."""
    x = np.asarray(values, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"{name} must be a 1-D sequence of numbers, got shape {x.shape}")
    if x.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or infinite values")
    if x.size < min_n:
        raise ValueError(f"{name} needs at least {min_n} values, got {x.size}")
    return x


def _check_level(value: float, name: str) -> None:
    if not 0.0 < value < 1.0:
        raise ValueError(f"{name} must be strictly between 0 and 1, got {value}")


def _check_margin(margin: float | None) -> float:
    if margin is None or not math.isfinite(margin) or margin <= 0.0:
        raise ValueError(f"margin must be a finite number > 0, got {margin}")
    return float(margin)


def _check_choice(value: str, name: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")


# --- intervals ----------------------------------------------------------------------------


def mean_ci(values: Sample, confidence: float = CONFIDENCE) -> Interval:
    """Mean with a Student-t interval: the per-condition number the report prints."""
    _check_level(confidence, "confidence")
    x = _sample(values, "values", min_n=1)
    n = int(x.size)
    mean = float(x.mean())
    if n < 2:
        return Interval(mean, math.nan, math.nan, n, math.nan, confidence)
    sd = float(x.std(ddof=1))
    half = float(sps.t.ppf(0.5 + confidence / 2.0, n - 1)) * sd / math.sqrt(n)
    return Interval(mean, mean - half, mean + half, n, sd, confidence)


def _welch_se_df(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Standard error of mean(a) - mean(b) and its Welch-Satterthwaite degrees of freedom."""
    va = float(a.var(ddof=1)) / a.size
    vb = float(b.var(ddof=1)) / b.size
    se2 = va + vb
    if se2 == 0.0:
        return 0.0, math.nan
    df = se2**2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    return math.sqrt(se2), df


def difference_ci(
    a: Sample,
    b: Sample,
    confidence: float = CONFIDENCE,
) -> DifferenceInterval:
    """Interval of ``mean(a) - mean(b)`` without assuming equal variances.

    When both samples are constant the difference is known exactly: the interval has zero
    width and ``df`` is NaN.
    """
    _check_level(confidence, "confidence")
    xa, xb = _sample(a, "a"), _sample(b, "b")
    diff = float(xa.mean() - xb.mean())
    se, df = _welch_se_df(xa, xb)
    half = 0.0 if se == 0.0 else float(sps.t.ppf(0.5 + confidence / 2.0, df)) * se
    return DifferenceInterval(diff, diff - half, diff + half, se, df, xa.size, xb.size, confidence)


# --- tests --------------------------------------------------------------------------------


def _mean_difference(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis) - np.mean(y, axis=axis)


def _permutation_p(a: np.ndarray, b: np.ndarray, shift: float, alternative: str) -> float:
    """p of a permutation test of mean(a) - mean(b) against `shift` (scipy's, exact where
    it can enumerate the arrangements). Used where both samples are constant: Welch's t is
    then infinite and its p is 0 whatever the number of trials, while exchanging labels
    gives the p those trials can support (1/6 for two against two, one-sided)."""
    result = sps.permutation_test(
        (a - shift, b), _mean_difference, permutation_type="independent", vectorized=True,
        alternative=alternative, n_resamples=PERMUTATIONS,
        rng=np.random.default_rng(PERMUTATION_SEED),
    )  # fmt: skip
    return float(result.pvalue)


def _cohen_d(a: np.ndarray, b: np.ndarray) -> float:
    """Standardised mean difference with the pooled SD; +-inf or NaN when both are constant."""
    diff = float(a.mean() - b.mean())
    pooled = ((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2)
    if pooled == 0.0:
        return math.nan if diff == 0.0 else math.copysign(math.inf, diff)
    return diff / math.sqrt(pooled)


def compare(
    a: Sample,
    b: Sample,
    *,
    alternative: Alternative = "two-sided",
    test: TestName = "welch",
) -> Comparison:
    """Two-sample test of ``a`` against ``b``, exactly as scipy computes it.

    "welch" is ``scipy.stats.ttest_ind(a, b, equal_var=False)``; "mannwhitney" is
    ``scipy.stats.mannwhitneyu(a, b)`` with scipy's defaults (exact p without ties, otherwise
    the tie-corrected normal approximation with continuity correction). ``alternative`` is
    about ``a`` relative to ``b``: "greater" means the claim that ``a`` is larger. Welch's
    p-value is NaN when both samples are constant and equal; such a test is never significant.
    """
    _check_choice(alternative, "alternative", _ALTERNATIVES)
    _check_choice(test, "test", _TESTS)
    xa, xb = _sample(a, "a"), _sample(b, "b")
    diff = float(xa.mean() - xb.mean())
    if test == "welch":
        res = sps.ttest_ind(xa, xb, equal_var=False, alternative=alternative)
        effect, effect_name = _cohen_d(xa, xb), "cohen_d"
        p = float(res.pvalue)
        if xa.var() == 0.0 and xb.var() == 0.0 and diff != 0.0:  # never p = 0 from n trials
            p = _permutation_p(xa, xb, 0.0, alternative)
    else:
        res = sps.mannwhitneyu(xa, xb, alternative=alternative)
        # U counts pairs with a > b (ties as halves), so this is P(a > b) - P(a < b).
        effect = 2.0 * float(res.statistic) / (xa.size * xb.size) - 1.0
        effect_name = "rank_biserial"
    return Comparison(
        test=test,
        alternative=alternative,
        statistic=float(res.statistic),
        p_value=p if test == "welch" else float(res.pvalue),
        mean_diff=diff,
        effect_size=effect,
        effect_name=effect_name,
        n_a=int(xa.size),
        n_b=int(xb.size),
    )


def _shifted_welch(
    a: np.ndarray, b: np.ndarray, null_diff: float, alternative: Literal["less", "greater"]
) -> tuple[float, float]:
    """One-sided Welch test of H0: mean(a) - mean(b) = null_diff; returns (t, p).

    Where both samples are constant t is infinite, and p comes from a permutation test
    instead, so that a few identical trials never give p = 0 (NaN on the boundary).
    """
    se, df = _welch_se_df(a, b)
    excess = float(a.mean() - b.mean()) - null_diff
    if se == 0.0:
        if excess == 0.0:
            return math.nan, math.nan
        return math.copysign(math.inf, excess), _permutation_p(a, b, null_diff, alternative)
    t = excess / se
    p = sps.t.sf(t, df) if alternative == "greater" else sps.t.cdf(t, df)
    return t, float(p)


def equivalence(a: Sample, b: Sample, margin: float) -> Comparison:
    """TOST: evidence that ``|mean(a) - mean(b)| < margin``, for "no difference" claims.

    A non-significant difference test is not evidence of no difference; TOST is. It runs two
    one-sided Welch tests, H1: difference > -margin and H1: difference < +margin, and its
    p-value is the larger of the two. ``statistic`` is the t of that binding test.
    """
    m = _check_margin(margin)
    xa, xb = _sample(a, "a"), _sample(b, "b")
    t_low, p_low = _shifted_welch(xa, xb, -m, "greater")
    t_high, p_high = _shifted_welch(xa, xb, +m, "less")
    if math.isnan(p_low) or math.isnan(p_high):
        t, p = math.nan, math.nan
    else:
        t, p = (t_low, p_low) if p_low >= p_high else (t_high, p_high)
    return _margin_comparison("tost", "equivalence", t, p, xa, xb, m)


def noninferiority(
    a: Sample,
    b: Sample,
    margin: float,
    *,
    higher_is_better: bool,
) -> Comparison:
    """One-sided Welch test that ``a`` is not worse than ``b`` by ``margin`` or more.

    For "at least as good as" claims (claim 5). With ``higher_is_better`` (energy) the
    alternative is ``mean(a) - mean(b) > -margin``; otherwise (deaths) it is
    ``mean(a) - mean(b) < +margin``. ``higher_is_better`` has no default: guessing it wrong
    silently flips the claim.
    """
    return _margin_test(a, b, margin, higher_is_better=higher_is_better, inferiority=False)


def _margin_test(
    a: Sample,
    b: Sample,
    margin: float,
    *,
    higher_is_better: bool,
    inferiority: bool,
) -> Comparison:
    """Non-inferiority test, or with ``inferiority`` its mirror: ``a`` worse by > margin."""
    m = _check_margin(margin)
    xa, xb = _sample(a, "a"), _sample(b, "b")
    null_diff = -m if higher_is_better else +m
    better: Literal["less", "greater"] = "greater" if higher_is_better else "less"
    worse: Literal["less", "greater"] = "less" if higher_is_better else "greater"
    alternative = worse if inferiority else better
    t, p = _shifted_welch(xa, xb, null_diff, alternative)
    test = "inferiority" if inferiority else "noninferiority"
    return _margin_comparison(test, alternative, t, p, xa, xb, m)


def _margin_comparison(
    test: str, alternative: str, t: float, p: float, xa: np.ndarray, xb: np.ndarray, m: float
) -> Comparison:
    """The result of a test against a margin (TOST, non-inferiority and its mirror)."""
    return Comparison(
        test=test,
        alternative=alternative,
        statistic=t,
        p_value=p,
        mean_diff=float(xa.mean() - xb.mean()),
        effect_size=_cohen_d(xa, xb),
        effect_name="cohen_d",
        n_a=int(xa.size),
        n_b=int(xb.size),
        margin=m,
    )


# --- multiplicity -------------------------------------------------------------------------


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values, in the input order.

    For a family of tests (e.g. one claim over several metrics): reject those whose adjusted
    p is below alpha. The i-th smallest p (0-based) is multiplied by ``m - i``, capped at 1,
    and made non-decreasing along the sorted order.
    """
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1:
        raise ValueError(f"p_values must be a 1-D sequence, got shape {p.shape}")
    if np.any(np.isnan(p)) or np.any((p < 0.0) | (p > 1.0)):
        raise ValueError("p_values must all lie in [0, 1] (no NaN)")
    m = p.size
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.maximum.accumulate(scaled)
    return [float(v) for v in adjusted]


# --- verdicts -----------------------------------------------------------------------------


@dataclass(frozen=True)
class RateRatio:
    """Deaths (or any count) per unit of exposure in a against b: their ratio, its
    interval and the test's p."""

    ratio: float
    low: float
    high: float
    p_value: float
    count_a: int
    count_b: int
    exposure_a: float
    exposure_b: float
    alternative: str
    confidence: float = CONFIDENCE


def rate_ratio(
    count_a: int, exposure_a: float, count_b: int, exposure_b: float,
    alternative: Alternative = "two-sided", confidence: float = CONFIDENCE,
) -> RateRatio:  # fmt: skip
    """Poisson rates with exposure: a's count per exposure over b's, with the exact
    conditional (binomial) interval of the ratio, and scipy's `poisson_means_test` for p
    ("less": a's rate is lower). Counts pooled over the seeds of a condition, each seed's
    exposure its judged window, so a trial with no death still counts its hours."""
    _check_choice(alternative, "alternative", _ALTERNATIVES)
    _check_level(confidence, "confidence")
    if min(exposure_a, exposure_b) <= 0.0 or min(count_a, count_b) < 0:
        raise ValueError("rate_ratio needs counts >= 0 and exposures > 0")
    scale = exposure_b / exposure_a
    total = count_a + count_b
    if total == 0:
        return RateRatio(math.nan, 0.0, math.inf, 1.0, 0, 0, exposure_a, exposure_b,
                         alternative, confidence)  # fmt: skip
    share = sps.binomtest(count_a, total).proportion_ci(confidence, method="exact")

    def ratio(p: float) -> float:
        return math.inf if p >= 1.0 else p / (1.0 - p) * scale

    p_value = float(
        sps.poisson_means_test(
            count_a, exposure_a, count_b, exposure_b, alternative=alternative
        ).pvalue
    )
    estimate = (count_a / exposure_a) / (count_b / exposure_b) if count_b else math.inf
    return RateRatio(estimate, ratio(share.low), ratio(share.high), p_value, count_a,
                     count_b, exposure_a, exposure_b, alternative, confidence)  # fmt: skip


def permutation_p(a: Sample, b: Sample, claim: Claim, margin: float | None = None) -> float:
    """The p-value a permutation test gives the same hypothesis as :func:`verdict`'s test
    of ``claim``: a robustness check that assumes no normality (label exchange of the
    trials, exact where scipy can enumerate the arrangements)."""
    _check_choice(claim, "claim", _CLAIMS)
    xa, xb = _sample(a, "a"), _sample(b, "b")
    if claim in ("greater", "less"):
        return _permutation_p(xa, xb, 0.0, claim)
    m = _check_margin(margin)
    if claim == "equivalent":
        return max(_permutation_p(xa, xb, -m, "greater"), _permutation_p(xa, xb, m, "less"))
    if claim == "not less":
        return _permutation_p(xa, xb, -m, "greater")
    return _permutation_p(xa, xb, m, "less")


def one_sided_power(difference: float, se: float, df: float, alpha: float = ALPHA) -> float:
    """Power of a one-sided t-test (standard error ``se``, ``df`` degrees of freedom) to
    detect a true ``difference`` in its direction: scipy's noncentral t."""
    if not (se > 0.0 and math.isfinite(df)):
        return math.nan
    return float(sps.nct.sf(sps.t.ppf(1.0 - alpha, df), df, difference / se))


def power(a: Sample, b: Sample, claim: Claim, effect: float, alpha: float = ALPHA) -> float:
    """The chance that :func:`verdict`'s test of ``claim`` would conclude it, at these
    samples' sizes and SDs (Welch's standard error and df), in the case the claim's margin
    stands for: a true difference of ``effect`` in the claimed direction for "greater" and
    "less"; no true difference for "equivalent" (TOST at +-``effect``, the lower bound
    2 x one side's power - 1) and for "not less" / "not greater" (margin ``effect``).
    NaN where both samples are constant."""
    _check_choice(claim, "claim", _CLAIMS)
    se, df = _welch_se_df(_sample(a, "a"), _sample(b, "b"))
    one_side = one_sided_power(_check_margin(effect), se, df, alpha)
    if claim == "equivalent" and not math.isnan(one_side):
        return max(0.0, 2.0 * one_side - 1.0)
    return one_side


def _fmt(c: Comparison) -> str:
    return (
        f"{c.test} ({c.alternative}) p={c.p_value:.3g}, mean diff={c.mean_diff:.3g}, "
        f"{c.effect_name}={c.effect_size:.3g}"
    )


def verdict(
    a: Sample,
    b: Sample,
    claim: Claim,
    *,
    margin: float | None = None,
    alpha: float = ALPHA,
    test: TestName = "welch",
) -> Verdict:
    """Judge a claim about condition ``a`` against reference ``b``.

    The rules are checked in the order listed; the first that holds decides. "p" is the
    p-value of the named test and "significant" means p < ``alpha``; NaN is never significant.

    "greater" / "less" (a has a larger / smaller mean; ``margin`` optional):
      1. reproduced      if the one-sided ``test`` in the claimed direction is significant;
      2. not reproduced  if the two-sided ``test`` is significant with the effect the other
                         way, or if ``margin`` is given and TOST shows |difference| < margin;
      3. inconclusive    otherwise.
    "equivalent" (no difference, claim 4; ``margin`` required):
      1. reproduced      if TOST at ``margin`` is significant;
      2. not reproduced  if the two-sided ``test`` is significant;
      3. inconclusive    otherwise.
    "not less" / "not greater" (a is at least as good, claim 5, where higher / lower is
    better; ``margin`` required):
      1. reproduced      if the non-inferiority test at ``margin`` is significant;
      2. not reproduced  if the mirror test shows a worse than b by more than ``margin``;
      3. inconclusive    otherwise.

    ``alpha`` applies per claim; for a family of claims see :func:`holm`.
    """
    _check_choice(claim, "claim", _CLAIMS)
    _check_choice(test, "test", _TESTS)
    _check_level(alpha, "alpha")
    if claim == "greater" or claim == "less":
        outcome, reason, evidence = _directional(a, b, claim, margin, alpha, test)
    elif claim == "equivalent":
        outcome, reason, evidence = _equivalent(a, b, _check_margin(margin), alpha, test)
    else:
        higher = claim == "not less"
        outcome, reason, evidence = _noninferior(a, b, _check_margin(margin), alpha, higher)
    return Verdict(claim, outcome, reason, evidence, alpha)


_Decision = tuple[Outcome, str, tuple[Comparison, ...]]


def _directional(
    a: Sample,
    b: Sample,
    claim: Literal["greater", "less"],
    margin: float | None,
    alpha: float,
    test: TestName,
) -> _Decision:
    one_sided = compare(a, b, alternative=claim, test=test)
    if one_sided.significant(alpha):
        return "reproduced", f"claimed direction: {_fmt(one_sided)}", (one_sided,)
    two_sided = compare(a, b, alternative="two-sided", test=test)
    evidence: tuple[Comparison, ...] = (one_sided, two_sided)
    # Both effect sizes (Cohen's d, rank-biserial) are positive when a is larger.
    effect = two_sided.effect_size
    wrong_way = effect < 0.0 if claim == "greater" else effect > 0.0
    if two_sided.significant(alpha) and wrong_way:
        return "not reproduced", f"opposite direction: {_fmt(two_sided)}", evidence
    if margin is not None:
        tost = equivalence(a, b, margin)
        evidence = (*evidence, tost)
        if tost.significant(alpha):
            return "not reproduced", f"no difference beyond {tost.margin}: {_fmt(tost)}", evidence
    return "inconclusive", f"direction not shown: {_fmt(one_sided)}", evidence


def _equivalent(
    a: Sample,
    b: Sample,
    margin: float,
    alpha: float,
    test: TestName,
) -> _Decision:
    tost = equivalence(a, b, margin)
    if tost.significant(alpha):
        return "reproduced", f"equivalent within {margin}: {_fmt(tost)}", (tost,)
    diff = compare(a, b, alternative="two-sided", test=test)
    if diff.significant(alpha):
        return "not reproduced", f"significant difference: {_fmt(diff)}", (tost, diff)
    return "inconclusive", f"neither equivalent nor different: {_fmt(tost)}", (tost, diff)


def _noninferior(
    a: Sample,
    b: Sample,
    margin: float,
    alpha: float,
    higher_is_better: bool,
) -> _Decision:
    ni = noninferiority(a, b, margin, higher_is_better=higher_is_better)
    if ni.significant(alpha):
        return "reproduced", f"not worse by {margin}: {_fmt(ni)}", (ni,)
    inf = _margin_test(a, b, margin, higher_is_better=higher_is_better, inferiority=True)
    if inf.significant(alpha):
        return "not reproduced", f"worse by more than {margin}: {_fmt(inf)}", (ni, inf)
    return "inconclusive", f"non-inferiority not shown: {_fmt(ni)}", (ni, inf)
