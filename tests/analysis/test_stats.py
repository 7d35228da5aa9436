"""Known answers and cross-checks for igate.analysis.stats."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import roc_curve
from statsmodels.stats.proportion import proportion_confint

from igate.analysis import stats
from igate.analysis.stats import StatsInputError
from igate.errors import UserError

# ----------------------------------------------------------------------------- Wilson


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [(38, 42, 0.779, 0.962), (30, 42, 0.564, 0.828)],  # the paper's Table III, per hold
)
def test_wilson_matches_paper_table_iii(k, n, lo, hi):
    got_lo, got_hi = stats.wilson_interval(k, n)
    assert round(got_lo, 3) == lo
    assert round(got_hi, 3) == hi


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(min_value=1, max_value=5000),
    frac=st.floats(min_value=0.0, max_value=1.0),
    conf=st.sampled_from([0.8, 0.9, 0.95, 0.99]),
)
def test_wilson_matches_statsmodels(n, frac, conf):
    k = int(round(frac * n))
    lo, hi = stats.wilson_interval(k, n, confidence=conf)
    ref_lo, ref_hi = proportion_confint(k, n, alpha=1 - conf, method="wilson")
    assert lo == pytest.approx(ref_lo, abs=1e-9)
    assert hi == pytest.approx(ref_hi, abs=1e-9)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


@pytest.mark.parametrize(
    ("k", "n", "conf"), [(1, 0, 0.95), (5, 4, 0.95), (-1, 4, 0.95), (2, 4, 1.0), (2, 4, 0.0), (1.5, 4, 0.95)]
)
def test_wilson_bad_input(k, n, conf):
    with pytest.raises(StatsInputError):
        stats.wilson_interval(k, n, confidence=conf)


def test_errors_are_user_errors():
    assert issubclass(StatsInputError, UserError)


# ----------------------------------------------------------------------------- bootstrap


def test_cluster_bootstrap_wider_than_frame_wilson_for_clustered_data():
    # 42 holds of 70 frames, each hold all-correct or all-wrong (38 right): the frames
    # carry no more information than the holds, so the clustered CI must be about as
    # wide as the per-hold Wilson interval, far wider than a per-frame Wilson on 2940.
    per_hold = np.r_[np.ones(38), np.zeros(4)]
    values = np.repeat(per_hold, 70)
    clusters = np.repeat(np.arange(42), 70)
    lo, hi = stats.cluster_bootstrap_ci(values, clusters, n_boot=4000, seed=1)
    f_lo, f_hi = stats.wilson_interval(int(values.sum()), values.size)
    assert lo < values.mean() < hi
    assert (hi - lo) > 3 * (f_hi - f_lo)
    # Resampling 42 Bernoulli(0.905) holds: normal-approximation half-width ~0.089.
    assert (hi - lo) == pytest.approx(2 * 1.96 * math.sqrt(0.905 * 0.095 / 42), rel=0.2)


def test_cluster_bootstrap_deterministic_and_degenerate_cases():
    v = np.array([1.0, 0.0, 1.0, 1.0, 0.0, 1.0])
    c = np.array([0, 0, 1, 1, 2, 2])
    assert stats.cluster_bootstrap_ci(v, c, n_boot=500, seed=3) == stats.cluster_bootstrap_ci(
        v, c, n_boot=500, seed=3
    )
    # One cluster: no between-cluster variation -> the interval collapses to the mean.
    lo, hi = stats.cluster_bootstrap_ci(v, np.zeros(6), n_boot=100, seed=0)
    assert lo == hi == pytest.approx(v.mean())
    # Identical clusters: every replicate has the same mean.
    lo, hi = stats.cluster_bootstrap_ci(np.tile([1.0, 0.0], 5), np.repeat(np.arange(5), 2), n_boot=100, seed=0)
    assert lo == hi == pytest.approx(0.5)


def test_cluster_bootstrap_bad_input():
    with pytest.raises(StatsInputError, match="clusters"):
        stats.cluster_bootstrap_ci([1.0, 0.0], [0], n_boot=10, seed=0)
    with pytest.raises(StatsInputError, match="values"):
        stats.cluster_bootstrap_ci([], [], n_boot=10, seed=0)
    with pytest.raises(StatsInputError, match="n_boot"):
        stats.cluster_bootstrap_ci([1.0], [0], n_boot=0, seed=0)


# ----------------------------------------------------------------------------- permutation


def test_two_vs_four_minimum_p_is_one_fifteenth():
    # The paper: "at two against four the smallest attainable p is 0.067".
    assert stats.min_attainable_p(2, 4) == pytest.approx(1 / 15)
    # The most extreme possible arrangement reaches it, and no arrangement goes below.
    p = stats.exact_permutation_test([0.95, 0.97], [0.60, 0.62, 0.64, 0.66])
    assert p == pytest.approx(1 / 15)
    assert round(p, 3) == 0.067
    assert stats.exact_permutation_test([0.95, 0.97], [0.60, 0.62, 0.64, 0.66], alternative="greater") == pytest.approx(
        1 / 15
    )
    assert stats.exact_permutation_test([0.95, 0.97], [0.60, 0.62, 0.64, 0.66], alternative="less") == 1.0


def test_permutation_known_p_by_hand():
    # a = [1, 2], b = [3, 4]: 6 splits, mean_diff of a-split {1,2}=-2, {1,3}=-1, {1,4}=0,
    # {2,3}=0, {2,4}=1, {3,4}=2.  |T| >= 2 on 2 of 6; T <= -2 on 1 of 6.
    assert stats.exact_permutation_test([1, 2], [3, 4]) == pytest.approx(2 / 6)
    assert stats.exact_permutation_test([1, 2], [3, 4], alternative="less") == pytest.approx(1 / 6)
    assert stats.min_attainable_p(2, 2) == pytest.approx(2 / 6)
    # No difference at all: every split ties, p = 1.
    assert stats.exact_permutation_test([5, 5], [5, 5, 5]) == 1.0


def test_permutation_overlapping_groups_not_significant():
    # Single-factor groups whose ranges overlap almost completely (paper: p = 0.53 there).
    p = stats.exact_permutation_test([0.638, 0.930], [0.737, 0.977, 0.85, 0.93])
    assert p > 0.3


@settings(max_examples=50, deadline=None)
@given(
    a=st.lists(st.floats(-10, 10, allow_nan=False), min_size=1, max_size=4),
    b=st.lists(st.floats(-10, 10, allow_nan=False), min_size=1, max_size=5),
)
def test_permutation_p_bounds(a, b):
    p = stats.exact_permutation_test(a, b)
    assert stats.min_attainable_p(len(a), len(b)) - 1e-12 <= p <= 1.0
    # Swapping the groups flips the sign of T: two-sided p is unchanged.
    assert stats.exact_permutation_test(b, a) == pytest.approx(p)


def test_permutation_bad_input():
    with pytest.raises(StatsInputError, match="statistic"):
        stats.exact_permutation_test([1], [2], statistic="t")
    with pytest.raises(StatsInputError, match="alternative"):
        stats.exact_permutation_test([1], [2], alternative="both")
    with pytest.raises(StatsInputError, match="group_b"):
        stats.exact_permutation_test([1], [])
    with pytest.raises(StatsInputError, match="too large"):
        stats.exact_permutation_test(np.arange(20), np.arange(20))


# ----------------------------------------------------------------------------- r, overlap


def test_pearson_r_against_numpy_and_constant():
    rng = np.random.default_rng(0)
    x = rng.normal(size=30)
    y = 0.5 * x + rng.normal(size=30)
    assert stats.pearson_r(x, y) == pytest.approx(np.corrcoef(x, y)[0, 1], abs=1e-12)
    assert stats.pearson_r([1, 2, 3], [2, 4, 6]) == pytest.approx(1.0)
    assert stats.pearson_r([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    assert math.isnan(stats.pearson_r([1, 1, 1], [1, 2, 3]))
    with pytest.raises(StatsInputError, match="equal length"):
        stats.pearson_r([1, 2], [1, 2, 3])
    with pytest.raises(StatsInputError, match="at least 2"):
        stats.pearson_r([1], [1])


def test_overlap_fraction_by_hand():
    # train = 0..100: 5th percentile 5.0, 95th 95.0 exactly (linear interpolation).
    train = np.arange(101, dtype=float)
    test = np.array([-1.0, 4.9, 5.0, 50.0, 95.0, 95.1, 200.0, 60.0])
    # inside [5, 95]: 5.0, 50.0, 95.0, 60.0 -> 4 of 8
    assert stats.overlap_fraction(test, train) == 0.5
    assert stats.overlap_fraction(test, train, lo_pct=0, hi_pct=100) == 6 / 8  # adds 4.9 and 95.1
    assert stats.overlap_fraction(train, train) == pytest.approx(91 / 101)
    with pytest.raises(StatsInputError, match="lo_pct"):
        stats.overlap_fraction(test, train, lo_pct=95, hi_pct=5)
    with pytest.raises(StatsInputError, match="NaN"):
        stats.overlap_fraction([np.nan], train)


# ----------------------------------------------------------------------------- verification


def test_det_curve_matches_sklearn_roc():
    rng = np.random.default_rng(7)
    gen = np.round(rng.normal(0.7, 0.1, 200), 3)  # rounding creates ties
    imp = np.round(rng.normal(0.3, 0.15, 400), 3)
    fmr, fnmr, thr = stats.det_curve(gen, imp)
    assert np.all(np.diff(thr) > 0) and thr[-1] == np.inf
    assert np.all(np.diff(fmr) <= 0) and np.all(np.diff(fnmr) >= 0)
    assert (fmr[0], fnmr[0], fmr[-1], fnmr[-1]) == (1.0, 0.0, 0.0, 1.0)
    y = np.r_[np.ones(gen.size), np.zeros(imp.size)]
    fpr, tpr, sk_thr = roc_curve(y, np.r_[gen, imp], drop_intermediate=False)
    for f, t, s in zip(fpr[1:], tpr[1:], sk_thr[1:]):  # sklearn's first threshold is +inf
        k = int(np.searchsorted(thr, s))
        assert thr[k] == s
        assert fmr[k] == pytest.approx(f) and 1 - fnmr[k] == pytest.approx(t)


def test_eer_known_answers():
    # Perfect separation: EER 0 at the lowest genuine score.
    assert stats.eer([0.8, 0.9, 1.0], [0.1, 0.2, 0.3]) == (0.0, 0.8)
    # By hand: genuine [0.4,0.6,0.8,0.9], impostor [0.1,0.3,0.5,0.7].  t=0.5: FMR 2/4,
    # FNMR 1/4; t=0.6: FMR {0.7} = 1/4, FNMR {0.4} = 1/4 -> EER 0.25 at 0.6.
    e, t = stats.eer([0.4, 0.6, 0.8, 0.9], [0.1, 0.3, 0.5, 0.7])
    assert (e, t) == (0.25, 0.6)
    rng = np.random.default_rng(1)
    # Two unit-variance normals 2 apart: EER = Phi(-1) = 0.1587.
    e, t = stats.eer(rng.normal(2, 1, 20000), rng.normal(0, 1, 20000))
    assert e == pytest.approx(0.1587, abs=0.01)
    assert t == pytest.approx(1.0, abs=0.05)


def test_fnmr_at_fmr_known_answers_and_resolution():
    gen = [0.4, 0.6, 0.8, 0.9]
    imp = [0.1, 0.3, 0.5, 0.7]
    # FMR <= 0.25 allows one impostor accept: threshold just above 0.5 -> FNMR 1/4.
    fnmr, thr = stats.fnmr_at_fmr(gen, imp, 0.25)
    assert fnmr == 0.25 and 0.5 < thr <= 0.6
    # FMR 0: above every impostor -> only 0.8 and 0.9 accepted.
    fnmr, thr = stats.fnmr_at_fmr(gen, imp, 0.0)
    assert fnmr == 0.5 and 0.7 < thr < 0.8
    # 4 impostors cannot resolve FMR 0.1 (< 1/4).
    assert stats.fnmr_at_fmr(gen, imp, 0.1) is None
    # 1000 impostors can resolve 1e-3.
    rng = np.random.default_rng(0)
    out = stats.fnmr_at_fmr(rng.normal(2, 1, 500), rng.normal(0, 1, 1000), 1e-3)
    assert out is not None
    # ties: three impostors at 0.8 and FMR 0.5 of 4 -> the threshold must exclude all three.
    fnmr, thr = stats.fnmr_at_fmr([0.85, 0.9], [0.8, 0.8, 0.8, 0.2], 0.5)
    assert thr > 0.8 and fnmr == 0.0
    with pytest.raises(StatsInputError, match="fmr"):
        stats.fnmr_at_fmr(gen, imp, 1.5)
    with pytest.raises(StatsInputError, match="impostor"):
        stats.fnmr_at_fmr(gen, [], 0.1)
