"""Wilson intervals and rliable's aggregates against hand-computed values (and rliable 1.2.0's)."""

import numpy as np
import pytest

from perch_gym.util.stats import iqm, probability_of_improvement, stratified_bootstrap_ci, wilson_interval

# x: 9 of 12 successes over 3 tasks; y: 3 of 9. The expected values were worked out by hand
# (comments) and agree with rliable 1.2.0's aggregate_iqm / probability_of_improvement.
X = np.array([[1, 0, 1], [1, 1, 0], [0, 1, 1], [1, 1, 1]], float)
Y = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float)


def test_wilson_interval_against_known_values():
    low, high = wilson_interval(45, 50)  # 90% of 50: 78.6%-95.7% (Wilson 1927 formula)
    assert low == pytest.approx(0.786, abs=1e-3) and high == pytest.approx(0.957, abs=1e-3)
    # 1 of 4 by hand: centre (0.25 + 0.4802) / 1.9604 = 0.3725, half 0.3269
    assert wilson_interval(1, 4) == pytest.approx((0.04559, 0.69936), abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(5, 4)


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(X) == 1.0  # 12 scores: cut 3 each end, the middle 6 are all ones
    scores = np.array([[0.1, 0.9], [0.4, 0.3], [0.8, 0.2], [0.5, 0.7]])
    assert iqm(scores) == pytest.approx((0.3 + 0.4 + 0.5 + 0.7) / 4)
    assert iqm([2.0]) == 2.0
    with pytest.raises(ValueError, match="scores"):
        iqm([])


def test_probability_of_improvement_counts_ties_half():
    # each task: x's three 1s beat y's two 0s and tie its 1 (3 x 2.5), x's 0 ties two 0s (1): 8.5 / 12
    assert probability_of_improvement(X, Y) == pytest.approx(8.5 / 12)
    assert probability_of_improvement(Y, X) == pytest.approx(1 - 8.5 / 12)
    assert probability_of_improvement(X, X) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(X, Y[:, :2])


def test_stratified_bootstrap_is_reproducible_and_brackets_the_estimate():
    rng = np.random.default_rng(3)
    scores = rng.random((20, 4))
    low, high = stratified_bootstrap_ci(iqm, scores, reps=500, seed=1)
    assert low < iqm(scores) < high and high - low < 0.3
    assert stratified_bootstrap_ci(iqm, scores, reps=500, seed=1) == (low, high)
    constant = np.ones((5, 3))
    assert stratified_bootstrap_ci(iqm, constant, reps=50) == (1.0, 1.0)
    pair = stratified_bootstrap_ci(probability_of_improvement, X, Y, reps=300, seed=2)
    assert pair[0] <= 8.5 / 12 <= pair[1]


def test_the_vectorised_bootstrap_gives_the_per_replicate_interval():
    # Same draws, the statistic over all replicates at once or one replicate at a time.
    rng = np.random.default_rng(4)
    x, y = rng.integers(0, 3, (6, 4)).astype(float), rng.integers(0, 3, (5, 4)).astype(float)
    one_by_one = stratified_bootstrap_ci(probability_of_improvement, x, y, reps=400, seed=3)
    at_once = stratified_bootstrap_ci(probability_of_improvement, x, y, reps=400, seed=3, vectorised=True)
    assert at_once == pytest.approx(one_by_one, abs=1e-12)
    # With a leading axis each slice is its own pair; swapping the pair gives 1 minus it.
    stacked = probability_of_improvement(np.stack([X[:3], Y]), np.stack([Y, X[:3]]))
    assert stacked.shape == (2,)
    assert stacked[0] == pytest.approx(probability_of_improvement(X[:3], Y))
    assert stacked[0] + stacked[1] == pytest.approx(1.0)
