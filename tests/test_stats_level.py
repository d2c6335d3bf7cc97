"""Float noise decides nothing (issue 36's octile runs): two optimal paths of one query can differ
in the last bits of their cost, so accuracies within a relative 1e-9 are level, in the ranking and
in the paired comparisons."""

from __future__ import annotations

import numpy as np

from gridbench import stats
from gridbench.stats import Estimate, excludes, within


def test_an_estimate_a_few_ulps_outside_an_interval_is_within_it():
    reference = Estimate(value=0.9999999998782088, low=1.0, high=1.0, n=2630)
    assert within(Estimate(0.9999999998782084, 1.0, 1.0, 2630), reference)
    assert not within(Estimate(0.9999, 0.9998, 0.9999, 2630), reference)


def test_a_difference_of_float_noise_is_not_significant():
    assert not excludes(Estimate(1e-16, 1e-16, 2e-16, 100))
    assert excludes(Estimate(1e-3, 5e-4, 2e-3, 100))


def test_paired_accuracy_of_equally_long_octile_paths_is_level():
    rng = np.random.default_rng(0)
    n = 400
    acc = 1 - rng.random(n) * 1e-9
    noisy = acc + rng.choice([-1, 0, 1], n) * 2e-16  # the same costs summed in another order
    accuracy = np.column_stack([acc, noisy])
    success = np.ones((n, 2), dtype=bool)
    present = np.ones((n, 2), dtype=bool)
    time_s = np.column_stack([np.full(n, 1e-5), np.full(n, 2e-5)])
    counts = stats.scenario_resample(n, 500, 0)
    (paired,) = stats.compare_pairs(counts, [(0, 1)], present, success, accuracy, time_s)
    assert paired.significant["accuracy"] is False
    assert paired.significant["time"] is True
