"""The claim statistics agree with scipy and with hand computations, and the verdict rules fire."""

import math

import numpy as np
import pytest
from scipy import stats as sps

from emorl.experiments.stats import (
    compare,
    difference_ci,
    equivalence,
    holm,
    mean_ci,
    noninferiority,
    power,
    verdict,
)

ALTERNATIVES = ["two-sided", "less", "greater"]


def _samples(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two unequal-size, unequal-variance samples, like per-seed summaries of two conditions."""
    rng = np.random.default_rng(seed)
    return rng.normal(10.0, 2.0, size=12), rng.normal(9.0, 4.0, size=10)


# --- intervals ----------------------------------------------------------------------------


@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_mean_ci_matches_scipy_t_interval(confidence):
    x, _ = _samples()
    ci = mean_ci(x, confidence=confidence)
    low, high = sps.t.interval(confidence, x.size - 1, loc=x.mean(), scale=sps.sem(x))
    assert ci.n == x.size and not ci.degenerate
    assert ci.mean == pytest.approx(x.mean())
    assert ci.sd == pytest.approx(x.std(ddof=1))
    assert (ci.low, ci.high) == (pytest.approx(low), pytest.approx(high))


def test_mean_ci_of_one_value_is_flagged_with_nan_bounds():
    ci = mean_ci([3.5])
    assert ci.degenerate and ci.n == 1 and ci.mean == 3.5
    assert math.isnan(ci.low) and math.isnan(ci.high) and math.isnan(ci.sd)


def test_difference_ci_matches_hand_welch_satterthwaite():
    a, b = _samples(1)
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    half = sps.t.ppf(0.975, df) * math.sqrt(va + vb)
    diff = a.mean() - b.mean()
    ci = difference_ci(a, b, confidence=0.95)
    assert ci.difference == pytest.approx(diff)
    assert ci.df == pytest.approx(df)
    assert (ci.low, ci.high) == (pytest.approx(diff - half), pytest.approx(diff + half))
    # The interval excludes 0 exactly when the two-sided Welch test is significant at 5 %.
    p = sps.ttest_ind(a, b, equal_var=False).pvalue
    assert (ci.low > 0 or ci.high < 0) == (p < 0.05)


# --- tests --------------------------------------------------------------------------------


@pytest.mark.parametrize("alternative", ALTERNATIVES)
def test_welch_matches_scipy_for_every_alternative(alternative):
    a, b = _samples(2)
    got = compare(a, b, alternative=alternative, test="welch")
    ref = sps.ttest_ind(a, b, equal_var=False, alternative=alternative)
    assert got.test == "welch" and got.alternative == alternative
    assert got.statistic == pytest.approx(ref.statistic)
    assert got.p_value == pytest.approx(ref.pvalue)
    assert (got.n_a, got.n_b) == (a.size, b.size)
    assert got.mean_diff == pytest.approx(a.mean() - b.mean())
    pooled = ((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2)
    assert got.effect_name == "cohen_d"
    assert got.effect_size == pytest.approx((a.mean() - b.mean()) / math.sqrt(pooled))


def test_welch_statistic_matches_hand_formula_and_direction():
    a, b = [5.0, 6.0, 7.0, 8.0], [1.0, 2.0, 2.5]
    t = (np.mean(a) - np.mean(b)) / math.sqrt(np.var(a, ddof=1) / 4 + np.var(b, ddof=1) / 3)
    greater = compare(a, b, alternative="greater")
    less = compare(a, b, alternative="less")
    assert greater.statistic == pytest.approx(t)
    assert greater.p_value < 0.05 < less.p_value
    assert greater.p_value + less.p_value == pytest.approx(1.0)


@pytest.mark.parametrize("alternative", ALTERNATIVES)
def test_mannwhitney_matches_scipy_with_ties(alternative):
    a = np.array([3, 1, 4, 1, 5, 9, 2, 6, 5, 3], dtype=float)
    b = np.array([2, 7, 1, 8, 2, 8, 1, 8, 2, 8, 4], dtype=float)
    got = compare(a, b, alternative=alternative, test="mannwhitney")
    ref = sps.mannwhitneyu(a, b, alternative=alternative)
    assert got.statistic == pytest.approx(ref.statistic)
    assert got.p_value == pytest.approx(ref.pvalue)
    # Rank-biserial by brute force over all pairs: P(a > b) - P(a < b).
    gt = sum(x > y for x in a for y in b)
    lt = sum(x < y for x in a for y in b)
    assert got.effect_name == "rank_biserial"
    assert got.effect_size == pytest.approx((gt - lt) / (a.size * b.size))


def test_tost_equals_max_of_two_scipy_one_sided_tests_on_shifted_data():
    a, b = _samples(3)
    margin = 2.5
    p_low = sps.ttest_ind(a + margin, b, equal_var=False, alternative="greater").pvalue
    p_high = sps.ttest_ind(a - margin, b, equal_var=False, alternative="less").pvalue
    got = equivalence(a, b, margin)
    assert got.test == "tost" and got.margin == margin
    assert got.p_value == pytest.approx(max(p_low, p_high))
    binding = "greater" if p_low >= p_high else "less"
    shifted = a + margin if binding == "greater" else a - margin
    ref = sps.ttest_ind(shifted, b, equal_var=False, alternative=binding)
    assert got.statistic == pytest.approx(ref.statistic)


@pytest.mark.parametrize("higher_is_better", [True, False])
def test_noninferiority_matches_scipy_on_shifted_data(higher_is_better):
    a, b = _samples(4)
    margin = 1.5
    if higher_is_better:
        ref = sps.ttest_ind(a + margin, b, equal_var=False, alternative="greater")
    else:
        ref = sps.ttest_ind(a - margin, b, equal_var=False, alternative="less")
    got = noninferiority(a, b, margin, higher_is_better=higher_is_better)
    assert got.p_value == pytest.approx(ref.pvalue)
    assert got.statistic == pytest.approx(ref.statistic)


def test_holm_on_a_hand_computed_example():
    # Sorted: 0.005*4=0.02, 0.01*3=0.03, 0.03*2=0.06, 0.04*1=0.04 -> running max 0.06.
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.6]) == pytest.approx([1.0, 1.0])
    assert holm([0.02]) == pytest.approx([0.02])
    assert holm([]) == []


# --- verdicts -----------------------------------------------------------------------------


def test_clearly_better_is_reproduced_and_clearly_worse_is_not():
    rng = np.random.default_rng(5)
    good, bad = rng.normal(20.0, 1.0, 10), rng.normal(10.0, 1.0, 10)
    for test in ("welch", "mannwhitney"):
        assert verdict(good, bad, "greater", test=test).outcome == "reproduced"
        assert verdict(bad, good, "greater", test=test).outcome == "not reproduced"
        assert verdict(bad, good, "less", test=test).outcome == "reproduced"


def test_identical_noisy_small_samples_are_inconclusive():
    x = [1.2, 0.3, 2.9]
    assert verdict(x, x, "greater").outcome == "inconclusive"
    assert verdict(x, x, "equivalent", margin=0.1).outcome == "inconclusive"
    assert verdict(x, x, "not less", margin=0.1).outcome == "inconclusive"


def test_no_difference_with_enough_data_is_equivalence():
    rng = np.random.default_rng(6)
    a, b = rng.normal(5.0, 1.0, 200), rng.normal(5.0, 1.0, 200)
    assert verdict(a, b, "equivalent", margin=0.5).outcome == "reproduced"
    # A claimed difference that TOST shows to be below the margin does not reproduce.
    v = verdict(a, b, "greater", margin=0.5)
    assert v.outcome == "not reproduced" and v.evidence[-1].test == "tost"
    assert verdict(a, b, "greater").outcome == "inconclusive"


def test_claimed_no_difference_with_a_clear_difference_is_not_reproduced():
    rng = np.random.default_rng(7)
    a, b = rng.normal(8.0, 1.0, 15), rng.normal(5.0, 1.0, 15)
    assert verdict(a, b, "equivalent", margin=0.5).outcome == "not reproduced"


def test_noninferiority_verdicts_in_both_directions():
    rng = np.random.default_rng(8)
    ref = rng.normal(10.0, 1.0, 100)
    slightly_worse = rng.normal(9.8, 1.0, 100)
    much_worse = rng.normal(7.0, 1.0, 100)
    assert verdict(slightly_worse, ref, "not less", margin=1.0).outcome == "reproduced"
    assert verdict(much_worse, ref, "not less", margin=1.0).outcome == "not reproduced"
    # Deaths: lower is better, so "at least as good" is "not greater".
    assert verdict(-slightly_worse, -ref, "not greater", margin=1.0).outcome == "reproduced"
    assert verdict(-much_worse, -ref, "not greater", margin=1.0).outcome == "not reproduced"


def test_a_few_constant_trials_never_give_p_zero():
    """Arbiter [0, 0] against random [8, 8] deaths/h: Welch's t is infinite, but two trials
    against two can give no p below 1/6 one-sided, so the claim is not yet reproduced."""
    arbiter, random = [0.0, 0.0], [8.0, 8.0]
    less = compare(arbiter, random, alternative="less")
    assert less.p_value == pytest.approx(1 / 6)
    assert compare(arbiter, random).p_value == pytest.approx(2 / 6)
    assert verdict(arbiter, random, "less").outcome == "inconclusive"
    assert equivalence([0.0, 0.0], [0.1, 0.1], margin=1.0).p_value == pytest.approx(1 / 6)
    many = compare([0.0] * 10, [8.0] * 10, alternative="less").p_value
    assert 0.0 < many < 1e-4, "with more trials the same difference becomes convincing"


def test_constant_samples_are_judged_exactly():
    zeros = [0.0] * 10
    assert math.isnan(compare(zeros, zeros).p_value)
    assert verdict(zeros, zeros, "equivalent", margin=0.5).outcome == "reproduced"
    assert verdict(zeros, zeros, "not greater", margin=0.5).outcome == "reproduced"
    assert verdict(zeros, zeros, "less").outcome == "inconclusive"


# --- bad input ----------------------------------------------------------------------------


def _one_line_error(call) -> str:
    with pytest.raises(ValueError) as info:
        call()
    message = str(info.value)
    assert message and "\n" not in message
    return message


def test_bad_samples_raise_one_line_value_errors():
    good = [1.0, 2.0, 3.0]
    assert "NaN" in _one_line_error(lambda: mean_ci([1.0, math.nan]))
    assert "empty" in _one_line_error(lambda: mean_ci([]))
    assert "at least 2" in _one_line_error(lambda: compare([1.0], good))
    assert "at least 2" in _one_line_error(lambda: difference_ci(good, [2.0]))
    assert "empty" in _one_line_error(lambda: equivalence(good, [], 1.0))
    assert "NaN" in _one_line_error(lambda: verdict(good, [1.0, math.inf], "greater"))
    assert "1-D" in _one_line_error(lambda: compare([[1.0, 2.0]], good))


def test_bad_options_raise_one_line_value_errors():
    good, other = [1.0, 2.0, 3.0], [2.0, 3.0, 5.0]
    assert "alternative" in _one_line_error(lambda: compare(good, other, alternative="bigger"))
    assert _one_line_error(lambda: compare(good, other, test="ttest")).startswith("test must be")
    assert "margin" in _one_line_error(lambda: equivalence(good, other, 0.0))
    assert "margin" in _one_line_error(lambda: verdict(good, other, "equivalent"))
    assert "claim" in _one_line_error(lambda: verdict(good, other, "better"))
    assert "confidence" in _one_line_error(lambda: mean_ci(good, confidence=95))
    assert "alpha" in _one_line_error(lambda: verdict(good, other, "less", alpha=0.0))
    assert "p_values" in _one_line_error(lambda: holm([0.2, math.nan]))


def test_deaths_are_compared_as_rates_with_exposure():
    """30 deaths in 10 h against 60 in 10 h: ratio 0.5 with an exact interval, and p from
    scipy's Poisson means test; no deaths at all is no evidence, never p = 0."""
    from emorl.experiments.stats import rate_ratio

    r = rate_ratio(30, 10.0, 60, 10.0, alternative="less")
    assert r.ratio == pytest.approx(0.5) and r.low < 0.5 < r.high < 0.8
    assert r.p_value < 0.01
    same = rate_ratio(0, 5.0, 0, 5.0, alternative="less")
    assert same.p_value == 1.0 and same.low == 0.0 and same.high == math.inf
    longer = rate_ratio(10, 20.0, 10, 10.0)
    assert longer.ratio == pytest.approx(0.5), "exposure counts: the same deaths in twice the time"


def test_power_is_the_rate_at_which_the_test_concludes_its_claim():
    """Simulated: draw two conditions with the SDs and sizes given, a true difference of one
    margin (or none, for the margin claims), judge each draw; the fraction that reproduces
    is the power the formula gives, within the simulation's error."""
    rng = np.random.default_rng(3)
    sizes, sds, margin = (20, 20), (1.0, 1.5), 0.8
    for claim, shift in (("greater", margin), ("equivalent", 0.0), ("not less", 0.0)):
        hits = 0
        draws = 2000
        for _ in range(draws):
            a = rng.normal(shift, sds[0], sizes[0])
            b = rng.normal(0.0, sds[1], sizes[1])
            hits += verdict(a, b, claim, margin=margin).outcome == "reproduced"
        expected = power(_exact(sds[0], sizes[0]), _exact(sds[1], sizes[1]), claim, margin)
        assert abs(hits / draws - expected) < 0.04, (claim, hits / draws, expected)


def _exact(sd: float, n: int) -> np.ndarray:
    """n values whose sample SD is exactly `sd` (power depends on the SDs, not the draw)."""
    z = np.linspace(-1.0, 1.0, n)
    return z / z.std(ddof=1) * sd


def test_power_is_nan_for_constant_samples_and_grows_with_seeds():
    assert math.isnan(power([1.0, 1.0, 1.0], [2.0, 2.0], "greater", 0.5))
    few, many = _exact(1.0, 5), _exact(1.0, 40)
    for claim in ("greater", "less", "equivalent", "not less", "not greater"):
        assert power(few, few, claim, 0.5) < power(many, many, claim, 0.5) <= 1.0
    assert power(few, few, "equivalent", 0.5) <= power(few, few, "not less", 0.5)
