"""gridbench's statistics (the run summary's and the leaderboard's) on synthetic data with known
truth, all with fixed seeds.

Calibration: intervals contain the true value about 95% of the time over many synthetic draws,
comparisons call a real difference significant, and call no difference significant at about the
nominal 5% rate. Many draws share one resample matrix (one column per draw), so each check is one
matrix product.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from gridbench import stats
from gridbench.stats import Estimate, bootstrap_ci, summarize

DRAWS = 1000  # synthetic data sets per calibration check
N = 200  # scenarios per data set
N_BOOT = 1000


def _interval_blocks(
    data: np.ndarray, mask: np.ndarray | None = None, blocks: int = 4, seed: int = 0
) -> np.ndarray:
    """(2, draws) bootstrap intervals of the column means of ``data`` (n, draws): a fresh resample
    matrix for each block of columns."""
    out = []
    for k, cols in enumerate(np.array_split(np.arange(data.shape[1]), blocks)):
        counts = stats.resample_counts(data.shape[0], N_BOOT, seed=seed * 100 + k)
        _, reps = stats.weighted_means(
            counts, data[:, cols], None if mask is None else mask[:, cols]
        )
        out.append(stats.percentile_interval(reps))
    return np.hstack(out)


def _rate(flags: np.ndarray) -> float:
    return float(np.mean(flags))


def test_resample_counts_are_multinomial_draws():
    counts = stats.resample_counts(50, 300, seed=1)
    assert counts.shape == (300, 50)
    assert np.all(counts.sum(axis=1) == 50)
    assert abs(counts.mean() - 1.0) < 1e-6
    assert np.array_equal(counts, stats.resample_counts(50, 300, seed=1))
    assert not np.array_equal(counts, stats.resample_counts(50, 300, seed=2))


def test_weighted_means_match_resampling_by_index():
    rng = np.random.default_rng(3)
    x = rng.normal(10.0, 2.0, size=80)
    mask = rng.random(80) < 0.7
    counts = stats.resample_counts(80, 200, seed=4)
    point, reps = stats.weighted_means(counts, x, mask)
    assert point[0] == pytest.approx(x[mask].mean())
    expected = (counts * np.where(mask, x, 0)).sum(axis=1) / (counts * mask).sum(axis=1)
    np.testing.assert_allclose(reps[:, 0], expected, rtol=1e-5)


def test_a_difference_seen_on_two_scenarios_only_is_not_significant():
    """Resamples that miss both scenarios give a difference of exactly 0 (no rounding to a tiny
    positive number), so the lower bound is 0 and the interval does not exclude 0."""
    diffs = np.zeros(200)
    diffs[:2] = 0.1
    (est,) = stats.mean_estimates(stats.resample_counts(200, 2000, seed=8), diffs)
    assert est.low == 0.0 and est.high > 0
    assert not stats.excludes(est)


def test_bootstrap_ci_is_the_shared_resample_and_quantile_code():
    x = np.random.default_rng(5).lognormal(size=300)
    mean = bootstrap_ci(x, "mean", n_boot=4000, seed=7)
    assert mean == stats.mean_estimates(stats.scenario_resample(300, 4000, seed=7), x)[0]
    p95 = bootstrap_ci(x, "p95", n_boot=4000, seed=7)
    assert p95 == stats.quantile_ci(x, 0.95, 4000, stats.quantile_generator(7))
    assert bootstrap_ci(x, "median", seed=7) == bootstrap_ci(x, "p50", seed=7)
    with pytest.raises(ValueError, match="unknown statistic"):
        bootstrap_ci(x, "mode")


def test_mean_interval_agrees_with_resampling_by_index():
    x = np.random.default_rng(5).lognormal(size=300)
    ours = bootstrap_ci(x, "mean", n_boot=4000, seed=6)
    idx = np.random.default_rng(7).integers(0, 300, size=(4000, 300))
    low, high = np.quantile(x[idx].mean(axis=1), [0.025, 0.975])
    assert ours.value == pytest.approx(x.mean())
    assert ours.low == pytest.approx(low, rel=0.02)
    assert ours.high == pytest.approx(high, rel=0.02)


def _rows(n: int = 120, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        ok = bool(rng.random() < 0.8)
        rows.append(
            {
                "scenario_id": f"s{i:04d}",
                "scenario_index": i,
                "success": ok,
                "status": "ok" if ok else ("too-long" if i % 2 else "no-path"),
                "accuracy": float(rng.uniform(0.7, 1.0)) if ok else None,
                "time_s": float(rng.lognormal(-7, 0.5)),
                "expansions": int(rng.integers(10, 100)),
                "samples": 0,
                "steps": 0,
                "info": {"train_steps": 50} if i % 3 == 0 else {},
            }
        )
    return rows


def test_summarize_point_estimates_failures_and_counters():
    rows = _rows()
    s = summarize("a", rows, seed=3, n_boot=500)
    solved = [r for r in rows if r["success"]]
    assert s.queries == 120 and s.success.n == 120
    assert s.success.value == pytest.approx(len(solved) / 120)
    assert s.accuracy.value == pytest.approx(np.mean([r["accuracy"] for r in solved]))
    assert s.accuracy.n == len(solved)
    assert s.time_median.value == np.median([r["time_s"] for r in rows])
    assert s.success.low <= s.success.value <= s.success.high
    failed = [r["status"] for r in rows if not r["success"]]
    assert s.failures == {k: failed.count(k) for k in sorted(set(failed))}
    assert list(s.failures) == sorted(s.failures)
    assert s.counters["expansions"].value == pytest.approx(np.mean([r["expansions"] for r in rows]))
    # Per-query training from info, over the queries that report it.
    assert s.counters["train_steps"].value == 50 and s.counters["train_steps"].n == 40
    assert s.counters["train_time_s"].n == 0 and not s.untrained


def test_summarize_is_deterministic_and_independent_of_row_order():
    rows = _rows()
    a = summarize("a", rows, seed=1, n_boot=500)
    assert summarize("a", rows[::-1], seed=1, n_boot=500) == a
    assert summarize("a", rows, seed=2, n_boot=500) != a


def test_summarize_of_an_untrained_run():
    rows = [
        {
            "success": False,
            "status": "untrained",
            "reason": "gridbench train x",
            "accuracy": None,
            "time_s": None,
        }
        for _ in range(5)
    ]
    s = summarize("x", rows)
    assert s.untrained and s.failures == {"untrained": 5}
    assert s.time_median.n == 0 and s.accuracy.n == 0
    assert not summarize("x", []).untrained


def test_compare_pairs_matches_single_pair_statistics():
    rng = np.random.default_rng(21)
    n = 150
    success = rng.random((n, 3)) < [0.9, 0.7, 0.8]
    accuracy = np.where(success, rng.uniform(0.8, 1.0, (n, 3)), np.nan)
    time_s = rng.lognormal(-6, 0.4, (n, 3)) * [1.0, 2.0, 1.0]
    present = np.ones((n, 3), dtype=bool)
    present[100:, 2] = False
    counts = stats.scenario_resample(n, 1000, seed=4)
    a_b, a_c = stats.compare_pairs(counts, [(0, 1), (0, 2)], present, success, accuracy, time_s)
    assert a_b.success.value == pytest.approx(success[:, 0].mean() - success[:, 1].mean())
    assert a_b.mcnemar == stats.mcnemar(success[:, 0], success[:, 1])
    assert a_c.success.n == 100 and a_c.mcnemar == stats.mcnemar(success[:100, 0], success[:100, 2])
    ratio = np.exp(np.mean(np.log(time_s[:, 1] / time_s[:, 0])))
    assert a_b.time_ratio.value == pytest.approx(ratio)
    assert a_b.significant["time"] and not a_c.significant["time"]
    assert stats.compare_pairs(counts, [], present, success, accuracy, time_s) == []


def test_empty_and_all_masked_columns_are_nan_not_warnings():
    counts = stats.resample_counts(10, 50, seed=0)
    values = np.column_stack([np.arange(10.0), np.full(10, np.nan)])
    est = stats.mean_estimates(counts, values)
    assert est[0].n == 10 and not math.isnan(est[0].low)
    assert est[1].n == 0 and math.isnan(est[1].value)
    assert stats.quantile_ci(np.array([]), 0.5).n == 0


@pytest.mark.parametrize("q", [0.5, 0.95, 0.0, 1.0])
@pytest.mark.parametrize("n", [1, 2, 7, 400])
def test_order_statistic_bootstrap_matches_brute_force(q: float, n: int):
    """The Beta shortcut draws np.quantile of a resample with its exact law: its percentiles
    agree with brute-force resampling (60 000 replicates each)."""
    x = np.random.default_rng(n).lognormal(size=n)
    value, reps = stats.quantile_replicates(x, q, n_boot=60_000, seed=1)
    assert value == np.quantile(x, q)
    idx = np.random.default_rng(2).integers(0, n, size=(60_000, n))
    brute = np.quantile(x[idx], q, axis=1)
    probs = [0.025, 0.25, 0.5, 0.75, 0.975]
    spread = np.quantile(brute, 0.975) - np.quantile(brute, 0.025)
    tol = 0.03 * spread + 1e-12
    np.testing.assert_allclose(np.quantile(reps, probs), np.quantile(brute, probs), atol=tol)


def test_binomial_p_value_matches_scipy():
    for n in (1, 2, 5, 10, 31, 100, 1000, 5000):
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
            expected = scipy_stats.binomtest(k, n, 0.5).pvalue
            assert stats.binomial_two_sided_p(k, n) == pytest.approx(expected, rel=1e-9, abs=1e-300)
    assert stats.binomial_two_sided_p(0, 0) == 1.0


def test_mcnemar_counts_discordant_pairs():
    a = np.array([1, 1, 1, 0, 0, 1], dtype=bool)
    b = np.array([1, 0, 0, 0, 1, 1], dtype=bool)
    test = stats.mcnemar(a, b)
    assert (test.only_a, test.only_b) == (2, 1)
    assert test.p_value == pytest.approx(1.0)
    assert stats.mcnemar(np.ones(5, bool), np.ones(5, bool)).p_value == 1.0


def test_success_interval_covers_the_true_rate_about_95_percent():
    p = 0.3
    data = (np.random.default_rng(10).random((N, DRAWS)) < p).astype(float)
    low, high = _interval_blocks(data, seed=1)
    coverage = _rate((low <= p) & (p <= high))
    assert 0.93 <= coverage <= 0.97, coverage


def test_masked_mean_interval_covers_the_true_mean_about_95_percent():
    """Accuracy-like: the mean of a Beta(8, 2) value over the scenarios that succeeded (80%)."""
    rng = np.random.default_rng(11)
    data = rng.beta(8.0, 2.0, size=(N, DRAWS))
    solved = rng.random((N, DRAWS)) < 0.8
    low, high = _interval_blocks(data, solved, seed=2)
    coverage = _rate((low <= 0.8) & (0.8 <= high))
    assert 0.92 <= coverage <= 0.97, coverage


@pytest.mark.parametrize(
    ("q", "truth", "lowest"),
    [
        (0.5, 1.0, 0.93),
        # The percentile bootstrap of a tail quantile of a skewed law under-covers a little
        # (brute-force resampling gives the same 92% here): a property of the method.
        (0.95, math.exp(1.6448536269514722), 0.90),
    ],
)
def test_quantile_interval_covers_the_true_quantile_about_95_percent(
    q: float, truth: float, lowest: float
):
    rng = np.random.default_rng(12)
    hits = []
    for draw in range(DRAWS):
        times = rng.lognormal(0.0, 1.0, size=N)
        est = stats.quantile_ci(times, q, n_boot=N_BOOT, seed=draw)
        hits.append(est.low <= truth <= est.high)
    coverage = _rate(np.array(hits))
    assert lowest <= coverage <= 0.97, coverage


def _paired_successes(rng: np.random.Generator, pa: float, pb: float, draws: int):
    return rng.random((N, draws)) < pa, rng.random((N, draws)) < pb


def test_mcnemar_finds_a_real_success_difference():
    a, b = _paired_successes(np.random.default_rng(13), 0.90, 0.70, 200)
    power = _rate([stats.mcnemar(a[:, j], b[:, j]).p_value < stats.ALPHA for j in range(200)])
    assert power >= 0.9, power


def test_mcnemar_false_positive_rate_is_at_most_nominal():
    a, b = _paired_successes(np.random.default_rng(14), 0.75, 0.75, DRAWS)
    rate = _rate([stats.mcnemar(a[:, j], b[:, j]).p_value < stats.ALPHA for j in range(DRAWS)])
    # The exact test is conservative: somewhat under 5%.
    assert 0.01 <= rate <= 0.06, rate


def _paired_bootstrap_rejections(diffs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    low, high = _interval_blocks(diffs, mask, seed=3)
    return (low > 0) | (high < 0)


def test_paired_bootstrap_false_positive_rate_is_about_nominal():
    """Accuracy of two equally good planners on the same scenarios (correlated through the
    scenario's difficulty), compared on the scenarios both solved."""
    rng = np.random.default_rng(15)
    difficulty = rng.beta(8.0, 2.0, size=(N, DRAWS))
    acc_a = np.clip(difficulty + rng.normal(0, 0.05, size=(N, DRAWS)), 0, 1)
    acc_b = np.clip(difficulty + rng.normal(0, 0.05, size=(N, DRAWS)), 0, 1)
    both = (rng.random((N, DRAWS)) < 0.9) & (rng.random((N, DRAWS)) < 0.9)
    rate = _rate(_paired_bootstrap_rejections(acc_a - acc_b, both))
    assert 0.03 <= rate <= 0.08, rate


def test_paired_bootstrap_finds_a_real_time_difference():
    """B takes 15% longer than A on every scenario, with 30% noise per query (log scale)."""
    rng = np.random.default_rng(16)
    base = rng.lognormal(0.0, 1.0, size=(N, DRAWS))
    log_a = np.log(base) + rng.normal(0, 0.3, size=(N, DRAWS))
    log_b = np.log(base * 1.15) + rng.normal(0, 0.3, size=(N, DRAWS))
    power = _rate(_paired_bootstrap_rejections(log_b - log_a))
    null = _rate(
        _paired_bootstrap_rejections(log_a - (np.log(base) + rng.normal(0, 0.3, (N, DRAWS))))
    )
    assert power >= 0.9, power
    assert 0.03 <= null <= 0.08, null


def test_excludes_and_overlap():
    nan = Estimate(math.nan, math.nan, math.nan, 0)
    a = Estimate(0.5, 0.4, 0.6, 10)
    assert stats.excludes(Estimate(0.2, 0.1, 0.3, 10))
    assert stats.excludes(Estimate(-0.2, -0.3, -0.1, 10))
    assert not stats.excludes(Estimate(0.0, -0.1, 0.1, 10))
    assert not stats.excludes(Estimate(0.0, 0.0, 0.0, 10))
    assert not stats.excludes(nan)
    assert stats.overlap(a, Estimate(0.65, 0.6, 0.7, 10))
    assert not stats.overlap(a, Estimate(0.75, 0.7, 0.8, 10))
    assert stats.overlap(nan, nan)
    assert not stats.overlap(a, nan)


def test_within_is_the_value_in_the_reference_interval():
    nan = Estimate(math.nan, math.nan, math.nan, 0)
    best = Estimate(0.5, 0.4, 0.6, 10)
    assert stats.within(Estimate(0.45, 0.3, 0.5, 10), best)
    assert stats.within(Estimate(0.4, 0.39, 0.41, 10), best)  # the bound itself is within
    # Overlapping intervals are not enough: the value must lie in the reference's interval.
    assert not stats.within(Estimate(0.35, 0.2, 0.5, 10), best)
    assert stats.overlap(Estimate(0.35, 0.2, 0.5, 10), best)
    # A degenerate reference (every query solved) holds its own value only.
    perfect = Estimate(1.0, 1.0, 1.0, 40)
    assert stats.within(Estimate(1.0, 1.0, 1.0, 40), perfect)
    assert not stats.within(Estimate(0.95, 0.875, 1.0, 40), perfect)
    assert stats.within(nan, nan)
    assert not stats.within(best, nan) and not stats.within(nan, best)
