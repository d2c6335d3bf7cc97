"""Every interval and test of gridbench: seeded, vectorised bootstrap intervals and paired tests.

The ``gridbench run`` summary and the leaderboard both call :func:`summarize_arrays` (the summary
through :func:`summarize`), so for the same results and seed they print the same numbers.
Everything here is plain numpy (no scipy, pandas or matplotlib at run time) and deterministic for
a given seed.

- Resampling is over *scenarios*. A bootstrap on n scenarios is one matrix of resample counts
  ``W`` (``n_boot`` rows, one column per scenario; each row is a multinomial draw of n scenarios
  out of n), and :func:`scenario_resample` draws it from the seed and n alone. Every mean on those
  scenarios (a planner's success rate, its accuracy over its successes, a paired difference between
  two planners) is a ratio of weighted sums, ``W @ (x * m) / W @ m``, where the mask ``m`` marks
  the scenarios the statistic is defined on. All planners and pairs of one suite share ``W``, so a
  difference is resampled scenario by scenario: that is what makes the bootstrap paired. One
  matrix product computes thousands of replicates of hundreds of statistics.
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

import functools
import json
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Bootstrap replicates per statistic.
N_BOOT = 2000
#: Confidence level of every interval.
CONFIDENCE = 0.95
#: Significance level of every comparison.
ALPHA = 0.05
#: Per-query means a summary carries: the result counters, then the training that learners which
#: train on each query's own map report in a result's ``info``.
COUNTERS = ("expansions", "samples", "steps", "train_steps", "train_time_s")
#: The status of the results of a learned planner that has no weights for the suite.
UNTRAINED = "untrained"
#: The status of the results of a planner that does not apply to the suite (its movement model,
#: its kind of map): ``gridbench.runner.NOT_APPLICABLE``.
NOT_APPLICABLE = "not-applicable"
#: Statuses of runs that did not plan at all (not failures): listed apart, never ranked.
IDLE = (UNTRAINED, NOT_APPLICABLE)

_NAN = float("nan")
# Streams of one bootstrap seed: the scenario resample and the order-statistic draws.
_RESAMPLE, _QUANTILES = 0, 1

Seed = int | np.random.SeedSequence | np.random.Generator


@dataclass(frozen=True)
class Estimate:
    """A statistic with its 95% bootstrap confidence interval; NaN where there is no data."""

    value: float
    low: float
    high: float
    n: int

    def format(self, fmt: str = "{:.4f}") -> str:
        if self.n == 0 or np.isnan(self.value):
            return "n/a"
        return f"{fmt.format(self.value)} [{fmt.format(self.low)}, {fmt.format(self.high)}]"


_NO_DATA = Estimate(_NAN, _NAN, _NAN, 0)


def _generator(seed: Seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


def resample_counts(n: int, n_boot: int = N_BOOT, seed: Seed = 0) -> np.ndarray:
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


@functools.lru_cache(maxsize=2)
def scenario_resample(n: int, n_boot: int = N_BOOT, seed: int = 0) -> np.ndarray:
    """The resample counts of ``n`` scenarios under bootstrap seed ``seed``: the one matrix every
    mean on those scenarios uses (run summary, leaderboard entries and paired comparisons).
    Read-only, and drawn once for all the runs of a suite."""
    counts = resample_counts(n, n_boot, np.random.SeedSequence([seed, _RESAMPLE]))
    counts.flags.writeable = False
    return counts


def quantile_generator(seed: int = 0) -> np.random.Generator:
    """The generator of the order-statistic draws of bootstrap seed ``seed``."""
    return np.random.default_rng(np.random.SeedSequence([seed, _QUANTILES]))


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
        else _NO_DATA
        for j in range(point.size)
    ]


def quantile_replicates(
    values: np.ndarray, q: float, n_boot: int = N_BOOT, seed: Seed = 0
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
    seed: Seed = 0,
    confidence: float = CONFIDENCE,
) -> Estimate:
    """The ``q`` quantile of ``values`` with its percentile-bootstrap interval."""
    value, reps = quantile_replicates(values, q, n_boot, seed)
    n = int(np.count_nonzero(~np.isnan(np.asarray(values, dtype=float))))
    if n == 0:
        return _NO_DATA
    low, high = percentile_interval(reps, confidence)[:, 0]
    return Estimate(value, float(low), float(high), n)


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    statistic: str = "mean",
    n_boot: int = N_BOOT,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> Estimate:
    """``statistic`` (``mean``, ``median`` or ``pNN``) of one sample with its percentile-bootstrap
    interval: :func:`mean_estimates` over :func:`scenario_resample`, or :func:`quantile_ci`."""
    x = np.asarray(values, dtype=float).ravel()
    if statistic == "mean":
        return mean_estimates(scenario_resample(x.size, n_boot, seed), x, confidence=confidence)[0]
    if statistic == "median":
        q = 0.5
    elif statistic.startswith("p") and statistic[1:].isdigit() and int(statistic[1:]) <= 100:
        q = int(statistic[1:]) / 100.0
    else:
        raise ValueError(f"unknown statistic {statistic!r} (mean, median or pNN)")
    return quantile_ci(x, q, n_boot, quantile_generator(seed), confidence)


# --------------------------------------------------------------------------------------------
# One planner's summary on one suite


@dataclass(frozen=True)
class Summary:
    """The summary of one planner (one run) on one suite."""

    planner: str
    queries: int
    success: Estimate
    accuracy: Estimate  # over successful queries
    time_median: Estimate  # seconds, over the queries with a planning time
    time_p95: Estimate
    failures: dict[str, int]  # status -> count, over the queries that failed
    #: Mean per query of each of :data:`COUNTERS` (``n == 0`` where no result has it).
    counters: dict[str, Estimate] = field(default_factory=dict)

    @property
    def untrained(self) -> bool:
        """Every query is ``untrained``: a learned planner without weights for the suite."""
        return self.queries > 0 and self.failures.get(UNTRAINED, 0) == self.queries

    @property
    def not_applicable(self) -> bool:
        """Every query is ``not-applicable``: a planner that does not apply to the suite."""
        return self.queries > 0 and self.failures.get(NOT_APPLICABLE, 0) == self.queries

    @property
    def idle(self) -> bool:
        """Every query is untrained or not applicable (:data:`IDLE`): the run did not plan, and
        is listed apart rather than summarised as failures."""
        return self.queries > 0 and sum(self.failures.get(s, 0) for s in IDLE) == self.queries


def summarize_arrays(
    planner: str,
    success: np.ndarray,
    accuracy: np.ndarray,
    time_s: np.ndarray,
    status: Sequence[str] | np.ndarray,
    counters: Mapping[str, np.ndarray] | None = None,
    seed: int = 0,
    n_boot: int = N_BOOT,
) -> Summary:
    """The summary of one run from its results as arrays, one entry per scenario in suite order
    (NaN where a value is missing): success and accuracy (over successes) and each counter as
    means over :func:`scenario_resample`, planning time median and p95 by :func:`quantile_ci`."""
    ok = np.asarray(success, dtype=bool).ravel()
    n = ok.size
    counters = counters or {}
    columns = [ok.astype(float), np.asarray(accuracy, dtype=float).ravel()]
    columns += [np.asarray(counters.get(c, np.full(n, _NAN)), dtype=float) for c in COUNTERS]
    masks = [np.ones(n, dtype=bool), ok] + [np.ones(n, dtype=bool)] * len(COUNTERS)
    means = mean_estimates(
        scenario_resample(n, n_boot, seed), np.column_stack(columns), np.column_stack(masks)
    )
    times = np.asarray(time_s, dtype=float).ravel()
    times = times[np.isfinite(times)]
    rng = quantile_generator(seed)
    time_median = quantile_ci(times, 0.5, n_boot, rng)
    time_p95 = quantile_ci(times, 0.95, n_boot, rng)
    failed = Counter(str(s) for s, good in zip(status, ok, strict=True) if not good)
    return Summary(
        planner=planner,
        queries=n,
        success=means[0],
        accuracy=means[1],
        time_median=time_median,
        time_p95=time_p95,
        failures=dict(sorted(failed.items())),
        counters=dict(zip(COUNTERS, means[2:], strict=True)),
    )


def summarize(
    planner: str, rows: Sequence[Mapping[str, Any]], seed: int = 0, n_boot: int = N_BOOT
) -> Summary:
    """The summary of one run from its result rows (as ``Store.results`` gives them: ``success``,
    ``accuracy``, ``time_s``, ``status`` and the counters; a learner's per-query training in
    ``info``), in scenario order. The leaderboard computes the same numbers."""
    rows = sorted(rows, key=lambda r: (r.get("scenario_index", 0), str(r.get("scenario_id", ""))))

    def column(name: str) -> np.ndarray:
        return np.array([_number(r, name) for r in rows], dtype=float)

    return summarize_arrays(
        planner,
        np.array([bool(r["success"]) for r in rows], dtype=bool),
        column("accuracy"),
        column("time_s"),
        [str(r["status"]) for r in rows],
        {c: column(c) for c in COUNTERS},
        seed=seed,
        n_boot=n_boot,
    )


def _number(row: Mapping[str, Any], name: str) -> float:
    """``row[name]`` as a float (NaN where missing); a learner's per-query training figures are
    read from the row's ``info`` when the row has no such key."""
    value = row.get(name)
    if value is None and name in ("train_steps", "train_time_s"):
        info = row.get("info")
        if isinstance(info, str):
            try:
                info = json.loads(info)
            except ValueError:
                info = None
        value = info.get(name) if isinstance(info, Mapping) else None
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        return _NAN
    return float(value)


# --------------------------------------------------------------------------------------------
# Tests and paired comparisons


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


@dataclass(frozen=True)
class Paired:
    """A paired comparison of runs A and B on the scenarios both have results for."""

    success: Estimate  # A's success rate minus B's
    accuracy: Estimate  # mean of A's accuracy minus B's, on the scenarios both solved
    log_time_ratio: Estimate  # mean of log(B's time / A's time)
    time_ratio: Estimate  # its exponential: the geometric mean of B's time / A's (> 1: A faster)
    mcnemar: McNemar

    @property
    def significant(self) -> dict[str, bool]:
        """Per metric: success by McNemar at :data:`ALPHA`, the others when the interval of
        the difference excludes zero."""
        return {
            "success": self.mcnemar.p_value < ALPHA,
            "accuracy": excludes(self.accuracy),
            "time": excludes(self.log_time_ratio),
        }


def compare_pairs(
    counts: np.ndarray,
    pairs: Sequence[tuple[int, int]],
    present: np.ndarray,
    success: np.ndarray,
    accuracy: np.ndarray,
    time_s: np.ndarray,
    timed_on: np.ndarray | None = None,
) -> list[Paired]:
    """Paired comparisons of columns ``(i, j)`` of the ``(scenario, run)`` arrays (``present``:
    the run has a result for the scenario), all under the resample ``counts``. ``timed_on``
    (same shape: where each result was timed, e.g. its node) pairs planning times only on the
    scenarios whose two results were timed in the same place."""
    if not pairs:
        return []
    with np.errstate(divide="ignore", invalid="ignore"):
        log_t = np.where(time_s > 0, np.log(time_s), np.nan)
    diffs, masks = [], []
    for i, j in pairs:
        both = present[:, i] & present[:, j]
        timed = both if timed_on is None else both & (timed_on[:, i] == timed_on[:, j])
        diffs += [
            success[:, i].astype(float) - success[:, j],
            accuracy[:, i] - accuracy[:, j],
            log_t[:, j] - log_t[:, i],
        ]
        masks += [both, both & success[:, i] & success[:, j], timed]
    est = mean_estimates(counts, np.column_stack(diffs), np.column_stack(masks))
    out = []
    for k, (i, j) in enumerate(pairs):
        both = present[:, i] & present[:, j]
        succ, acc, log_ratio = est[3 * k : 3 * k + 3]
        ratio = Estimate(
            math.exp(log_ratio.value),
            math.exp(log_ratio.low),
            math.exp(log_ratio.high),
            log_ratio.n,
        )
        out.append(Paired(succ, acc, log_ratio, ratio, mcnemar(success[both, i], success[both, j])))
    return out


def excludes(estimate: Estimate, value: float = 0.0) -> bool:
    """True when the interval of ``estimate`` lies entirely on one side of ``value``."""
    if estimate.n == 0 or math.isnan(estimate.low) or math.isnan(estimate.high):
        return False
    slack = _level(value, estimate.low, estimate.high)
    return estimate.low > value + slack or estimate.high < value - slack


def overlap(a: Estimate, b: Estimate) -> bool:
    """True when the two intervals overlap; two undefined estimates count as overlapping, one
    undefined and one defined as not."""
    a_nan = a.n == 0 or math.isnan(a.value)
    b_nan = b.n == 0 or math.isnan(b.value)
    if a_nan or b_nan:
        return a_nan and b_nan
    return a.low <= b.high and b.low <= a.high


def within(estimate: Estimate, reference: Estimate) -> bool:
    """True when the value of ``estimate`` lies in the 95% interval of ``reference`` (the
    leaderboard's tie with the best of a group); two undefined estimates count as within, one
    undefined and one defined as not."""
    e_nan = estimate.n == 0 or math.isnan(estimate.value)
    r_nan = reference.n == 0 or math.isnan(reference.value)
    if e_nan or r_nan:
        return e_nan and r_nan
    slack = _level(estimate.value, reference.low, reference.high)
    return reference.low - slack <= estimate.value <= reference.high + slack


#: Figures within this relative distance are level: two optimal paths of one query can differ in
#: the last bits of their float cost (octile steps summed in another order), and a bootstrap
#: interval of equal values can miss its own mean by as much; neither must decide a rank or a
#: comparison.
LEVEL = 1e-9


def _level(*values: float) -> float:
    return LEVEL * max(1.0, *(abs(v) for v in values))


def _hmean(opt: np.ndarray | float, exp: np.ndarray | float) -> np.ndarray:
    """Harmonic mean of Opt and Exp, 0 where either is 0 (NaN stays NaN)."""
    opt, exp = np.asarray(opt, dtype=float), np.asarray(exp, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = 2.0 * opt * exp / (opt + exp)
    return np.where((opt == 0) | (exp == 0), 0.0, out)


def search_columns(
    cost: np.ndarray,
    expansions: np.ndarray,
    success: np.ndarray,
    ref_cost: np.ndarray,
    ref_expansions: np.ndarray,
    ref_success: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-query Opt, Exp and E / E_ref columns ``(n, 3)`` and the mask of the queries they are
    defined on (the reference found a path and expanded something), for
    :func:`search_efficiency`."""
    cost = np.asarray(cost, dtype=float)
    ref_cost = np.asarray(ref_cost, dtype=float)
    e = np.asarray(expansions, dtype=float)
    er = np.asarray(ref_expansions, dtype=float)
    ok = np.asarray(success, dtype=bool)
    defined = np.asarray(ref_success, dtype=bool) & (er > 0)
    safe = np.where(defined, er, 1.0)
    opt = ok & defined & (np.abs(np.nan_to_num(cost, nan=np.inf) - ref_cost) <= 1e-9)
    exp = np.where(ok, np.maximum(0.0, (safe - e) / safe), 0.0)
    ratio = e / safe
    return np.stack([opt.astype(float), exp, ratio], axis=1), defined


def search_efficiency(
    cost: np.ndarray,
    expansions: np.ndarray,
    ref_cost: np.ndarray,
    ref_expansions: np.ndarray,
    success: np.ndarray | None = None,
    ref_success: np.ndarray | None = None,
) -> dict[str, float]:
    """The metrics of Neural A* (Yonetani et al. 2021) of a search against a reference search
    on the same queries: ``opt`` = share of queries whose path is as short as the reference's;
    ``exp`` = mean of ``max(0, (E_ref - E) / E_ref)`` over queries (E = nodes expanded; 0 for a
    query without a path); ``hmean`` = harmonic mean of the two; ``ratio`` = the unfloored mean
    of ``E / E_ref`` (the floor of ``exp`` hides searches that expand more). Only queries where
    the reference found a path count; ``n`` says how many. ``success`` defaults to "a cost was
    given" (finite)."""
    cost = np.asarray(cost, dtype=float)
    ref_cost = np.asarray(ref_cost, dtype=float)
    success = np.isfinite(cost) if success is None else success
    ref_success = np.isfinite(ref_cost) if ref_success is None else ref_success
    columns, defined = search_columns(
        cost, expansions, success, ref_cost, ref_expansions, ref_success
    )
    n = int(defined.sum())
    if n == 0:
        return {"opt": _NAN, "exp": _NAN, "hmean": _NAN, "ratio": _NAN, "n": 0}
    opt, exp, ratio = columns[defined].mean(axis=0)
    return {
        "opt": float(opt),
        "exp": float(exp),
        "hmean": float(_hmean(opt, exp)),
        "ratio": float(ratio),
        "n": n,
    }


def search_efficiency_estimates(
    columns: np.ndarray, defined: np.ndarray, seed: int = 0, n_boot: int = N_BOOT
) -> dict[str, Estimate]:
    """:func:`search_efficiency` with bootstrap intervals (resampling queries), from
    :func:`search_columns`: ``opt``, ``exp``, ``ratio`` and ``hmean`` (the harmonic mean of each
    replicate's Opt and Exp)."""
    n = int(np.asarray(defined).shape[0])
    if not np.asarray(defined).any():
        return {k: _NO_DATA for k in ("opt", "exp", "hmean", "ratio")}
    counts = scenario_resample(n, n_boot, seed)
    mask = np.repeat(np.asarray(defined, dtype=bool)[:, None], 3, axis=1)
    point, reps = weighted_means(counts, columns, mask)
    interval = percentile_interval(reps)
    size = int(np.asarray(defined).sum())
    out = {
        name: Estimate(float(point[j]), float(interval[0, j]), float(interval[1, j]), size)
        for j, name in enumerate(("opt", "exp", "ratio"))
    }
    h_reps = _hmean(reps[:, 0], reps[:, 1])
    h_int = percentile_interval(h_reps[:, None])
    out["hmean"] = Estimate(
        float(_hmean(point[0], point[1])), float(h_int[0, 0]), float(h_int[1, 0]), size
    )
    return out
