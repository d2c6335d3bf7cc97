"""The leaderboard's statistics: seeded, vectorised bootstrap intervals and paired tests.

Everything here is plain numpy (no scipy at run time) and deterministic for a given seed.

- Resampling is over *scenarios*. One suite's bootstrap is one matrix of resample counts ``W``
  (``n_boot`` rows, one column per scenario; each row is a multinomial draw of n scenarios out of
  n). Every mean on that suite (a planner's success rate, its accuracy over its successes, a
  paired difference between two planners) is a ratio of weighted sums, ``W @ (x * m) / W @ m``,
  where the mask ``m`` marks the scenarios the statistic is defined on. All planners and pairs of
  one suite share ``W``, so a difference is resampled scenario by scenario: that is what makes the
  bootstrap paired. One matrix product computes thousands of replicates of hundreds of statistics.
- Quantiles (median and p95 planning time) use the exact law of a resample's order statistics
  instead of resampling: the (j+1)-th smallest of n uniforms is Beta(j+1, n-j), and a resample of
  sorted data ``x`` is ``x[floor(n * U)]`` for uniform ``U``. Drawing that Beta variable (and the
  next order statistic, for interpolation) gives replicates with exactly the distribution of
  ``np.quantile`` of a resample, in O(n_boot) instead of O(n_boot * n).
- Intervals are percentile intervals (the 2.5% and 97.5% quantiles of the replicates).
- Success is compared with McNemar's exact test (the two-sided binomial test on the discordant
  pairs); accuracy and planning time with the paired bootstrap (significant when the 95% interval
  of the difference excludes zero). Each comparison is tested at the 5% level on its own, without a
  correction for multiple comparisons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gridbench.metrics import Estimate

#: Bootstrap replicates per statistic.
N_BOOT = 2000
#: Confidence level of every interval.
CONFIDENCE = 0.95
#: Significance level of every comparison.
ALPHA = 0.05

_NAN = float("nan")


def _generator(seed: int | np.random.SeedSequence | np.random.Generator) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


def resample_counts(
    n: int, n_boot: int = N_BOOT, seed: int | np.random.SeedSequence | np.random.Generator = 0
) -> np.ndarray:
    """``(n_boot, n)`` float32 counts: how often each of ``n`` items is in each resample."""
    rng = _generator(seed)
    counts = np.zeros((n_boot, n), dtype=np.float32)
    if n == 0:
        return counts
    rows = max(1, min(n_boot, 1_000_000 // n))  # bounded memory for the index block
    offsets = (np.arange(rows, dtype=np.int64) * n)[:, None]
    for start in range(0, n_boot, rows):
        k = min(rows, n_boot - start)
        idx = rng.integers(0, n, size=(k, n), dtype=np.int64)
        idx += offsets[:k]
        counts[start : start + k] = np.bincount(idx.ravel(), minlength=k * n).reshape(k, n)
    return counts


def percentile_interval(replicates: np.ndarray, confidence: float = CONFIDENCE) -> np.ndarray:
    """``(2, k)``: the percentile interval of each column of ``replicates`` (NaNs ignored; NaN
    where a column has no finite replicate)."""
    reps = np.asarray(replicates, dtype=float)
    if reps.ndim == 1:
        reps = reps[:, None]
    alpha = (1.0 - confidence) / 2.0
    out = np.full((2, reps.shape[1]), _NAN)
    finite = np.isfinite(reps)
    full = finite.all(axis=0)
    if full.any():
        out[:, full] = np.quantile(reps[:, full], [alpha, 1.0 - alpha], axis=0)
    for j in np.flatnonzero(~full & finite.any(axis=0)):
        out[:, j] = np.quantile(reps[finite[:, j], j], [alpha, 1.0 - alpha])
    return out


def _valid(values: np.ndarray, mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """``values`` as a float ``(n, k)`` array and the mask of its usable (masked, finite) rows."""
    x = np.asarray(values, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    m = np.isfinite(x)
    if mask is not None:
        m &= np.asarray(mask, dtype=bool).reshape(x.shape)
    return x, m


def weighted_means(
    counts: np.ndarray, values: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Means of the columns of ``values`` (``(n, k)``) over the rows where ``mask`` is true.

    Returns the point estimates ``(k,)`` and their bootstrap replicates ``(n_boot, k)`` under the
    resample ``counts`` (NaN where a resample holds none of a column's masked rows).
    """
    x, m = _valid(values, mask)
    size = m.sum(axis=0)
    xm = np.where(m, x, 0.0)
    point = np.full(x.shape[1], _NAN)
    np.divide(xm.sum(axis=0), size, out=point, where=size > 0)
    # float32 products (BLAS sgemm) keep what matters exact: a resample of zeros sums to exactly
    # zero (so "the interval excludes 0" is never decided by rounding), and counts of successes
    # are integers.
    num = counts @ xm.astype(np.float32)
    den = counts @ m.astype(np.float32)
    reps = np.full(num.shape, _NAN)
    np.divide(num, den, out=reps, where=den > 0)
    return point, reps


def mean_estimates(
    counts: np.ndarray,
    values: np.ndarray,
    mask: np.ndarray | None = None,
    confidence: float = CONFIDENCE,
) -> list[Estimate]:
    """:func:`weighted_means` as one :class:`Estimate` per column."""
    point, reps = weighted_means(counts, values, mask)
    sizes = _valid(values, mask)[1].sum(axis=0)
    interval = percentile_interval(reps, confidence)
    return [
        Estimate(float(point[j]), float(interval[0, j]), float(interval[1, j]), int(sizes[j]))
        if sizes[j] > 0
        else Estimate(_NAN, _NAN, _NAN, 0)
        for j in range(point.size)
    ]


def quantile_replicates(
    values: np.ndarray,
    q: float,
    n_boot: int = N_BOOT,
    seed: int | np.random.SeedSequence | np.random.Generator = 0,
) -> tuple[float, np.ndarray]:
    """``np.quantile(values, q)`` and ``n_boot`` bootstrap replicates of it, drawn from the exact
    law of a resample's order statistics (see the module docstring). NaNs are dropped."""
    x = np.sort(np.asarray(values, dtype=float).ravel())
    x = x[~np.isnan(x)]
    n = x.size
    if n == 0:
        return _NAN, np.full(n_boot, _NAN)
    rng = _generator(seed)
    h = (n - 1) * q
    j = min(int(math.floor(h)), n - 1)
    frac = h - j
    u = rng.beta(j + 1, n - j, size=n_boot)
    low = x[np.minimum((u * n).astype(np.int64), n - 1)]
    if frac > 0 and j + 1 < n:
        # The next order statistic: the smallest of the n-j-1 uniforms above u.
        u_next = u + (1.0 - u) * rng.beta(1, n - j - 1, size=n_boot)
        high = x[np.minimum((u_next * n).astype(np.int64), n - 1)]
        reps = low + frac * (high - low)
    else:
        reps = low
    return float(np.quantile(x, q)), reps


def quantile_ci(
    values: np.ndarray,
    q: float,
    n_boot: int = N_BOOT,
    seed: int | np.random.SeedSequence | np.random.Generator = 0,
    confidence: float = CONFIDENCE,
) -> Estimate:
    """The ``q`` quantile of ``values`` with its percentile-bootstrap interval."""
    value, reps = quantile_replicates(values, q, n_boot, seed)
    n = int(np.count_nonzero(~np.isnan(np.asarray(values, dtype=float))))
    if n == 0:
        return Estimate(_NAN, _NAN, _NAN, 0)
    low, high = percentile_interval(reps, confidence)[:, 0]
    return Estimate(value, float(low), float(high), n)


def binomial_two_sided_p(k: int, n: int) -> float:
    """Exact two-sided p-value of ``k`` successes in ``n`` fair coin flips (the doubled smaller
    tail, capped at 1)."""
    if n == 0:
        return 1.0
    k = min(k, n - k)
    i = np.arange(k + 1)
    log_fact = np.concatenate([[0.0], np.cumsum(np.log(np.arange(1, n + 1)))])
    log_terms = log_fact[n] - log_fact[i] - log_fact[n - i] - n * math.log(2.0)
    top = log_terms.max()
    tail = math.exp(top) * float(np.exp(log_terms - top).sum())
    return min(1.0, 2.0 * tail)


@dataclass(frozen=True)
class McNemar:
    """McNemar's exact test on paired successes of A and B."""

    only_a: int  # scenarios A solved and B did not
    only_b: int  # scenarios B solved and A did not
    p_value: float


def mcnemar(a: np.ndarray, b: np.ndarray) -> McNemar:
    """McNemar's exact test of paired boolean outcomes ``a`` and ``b`` (same scenarios)."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    only_a = int(np.count_nonzero(a & ~b))
    only_b = int(np.count_nonzero(b & ~a))
    return McNemar(only_a, only_b, binomial_two_sided_p(only_a, only_a + only_b))


def excludes(estimate: Estimate, value: float = 0.0) -> bool:
    """True when the interval of ``estimate`` lies entirely on one side of ``value``."""
    if estimate.n == 0 or math.isnan(estimate.low) or math.isnan(estimate.high):
        return False
    return estimate.low > value or estimate.high < value


def overlap(a: Estimate, b: Estimate) -> bool:
    """True when the two intervals overlap; two undefined estimates count as overlapping, one
    undefined and one defined as not."""
    a_nan = a.n == 0 or math.isnan(a.value)
    b_nan = b.n == 0 or math.isnan(b.value)
    if a_nan or b_nan:
        return a_nan and b_nan
    return a.low <= b.high and b.low <= a.high
