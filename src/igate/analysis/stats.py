"""Small-sample statistics for the gesture and face evaluations (numpy + stdlib only).

Everything here is a pure function of its inputs.  Conventions shared by all callers:

* Proportions: ``wilson_interval`` is the score interval (Wilson 1927), the paper's
  choice for per-hold and per-frame accuracy (Table III: 38/42 -> [0.779, 0.962]).
  It matches ``statsmodels.stats.proportion.proportion_confint(method="wilson")``.
* Clustered data: frames of one cued hold are not independent (the operator formed
  the gesture once), so ``cluster_bootstrap_ci`` resamples whole clusters.
* Verification scores are **similarities**: higher means "same person", and a probe
  is *accepted* when ``score >= threshold``.  So, at a threshold t,
  FMR(t) = share of impostor scores >= t, FNMR(t) = share of genuine scores < t.

Bad input (empty arrays, n < successes, NaNs, unknown options) raises
:class:`StatsInputError`, naming the argument and what was expected.
"""

from __future__ import annotations

import itertools
import math
from statistics import NormalDist
from typing import Callable

import numpy as np

from igate.errors import UserError

__all__ = [
    "StatsInputError",
    "wilson_interval",
    "cluster_bootstrap_ci",
    "exact_permutation_test",
    "min_attainable_p",
    "pearson_r",
    "overlap_fraction",
    "eer",
    "fnmr_at_fmr",
    "det_curve",
]

# Enumerating every split is exact but combinatorial; C(24, 12) = 2.7 M splits is
# ~1 s of numpy here, so refuse beyond 5 M rather than silently hang.
MAX_PERMUTATION_SPLITS = 5_000_000


class StatsInputError(UserError, ValueError):
    """Invalid input to a statistics function (names the argument and the expectation)."""


# --------------------------------------------------------------------------- helpers


def _z(confidence: float) -> float:
    if not (0.0 < confidence < 1.0):
        raise StatsInputError(f"confidence must be in (0, 1); got {confidence!r}")
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def _vector(name: str, values, *, min_len: int = 1) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise StatsInputError(f"{name} must be a sequence of numbers; got {type(values).__name__}") from None
    if arr.ndim != 1:
        raise StatsInputError(f"{name} must be one-dimensional; got shape {arr.shape}")
    if arr.size < min_len:
        raise StatsInputError(f"{name} needs at least {min_len} value(s); got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise StatsInputError(f"{name} contains NaN or infinite values")
    return arr


# --------------------------------------------------------------------------- proportions


def wilson_interval(successes: int, n: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``successes / n``.

    Returns ``(lo, hi)`` clipped to [0, 1].  ``n == 0`` is an error (no information),
    not a (0, 1) interval, because callers report it as a figure.
    """
    if isinstance(successes, bool) or isinstance(n, bool):
        raise StatsInputError("successes and n must be integers, not booleans")
    if int(successes) != successes or int(n) != n:
        raise StatsInputError(f"successes and n must be integers; got {successes!r}, {n!r}")
    successes, n = int(successes), int(n)
    if n <= 0:
        raise StatsInputError(f"n (trials) must be > 0; got {n}")
    if not (0 <= successes <= n):
        raise StatsInputError(f"successes must be in [0, n={n}]; got {successes}")
    z = _z(confidence)
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = (z / denom) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # Analytically lo = 0 at k = 0 and hi = 1 at k = n; pin them against rounding.
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def cluster_bootstrap_ci(
    values,
    clusters,
    *,
    n_boot: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap CI of a per-frame mean, resampling whole clusters.

    ``values`` are per-frame numbers (e.g. 1.0 correct / 0.0 wrong), ``clusters`` the
    per-frame cluster id (the cued hold).  Each replicate draws as many clusters as
    there are, with replacement, and takes the frame-weighted mean over every frame of
    the drawn clusters -- the statistic the point estimate ``values.mean()`` is.
    Deterministic for a given ``seed``.  A single cluster gives a degenerate interval
    equal to the mean (there is no between-cluster variation to resample).
    """
    v = _vector("values", values)
    c = np.asarray(clusters)
    if c.shape != v.shape:
        raise StatsInputError(f"clusters must have one id per value ({v.size}); got shape {c.shape}")
    if int(n_boot) < 1:
        raise StatsInputError(f"n_boot must be >= 1; got {n_boot!r}")
    alpha = 1.0 - confidence
    _z(confidence)  # validates the range
    _, idx = np.unique(c, return_inverse=True)
    k = int(idx.max()) + 1
    sums = np.bincount(idx, weights=v, minlength=k)
    counts = np.bincount(idx, minlength=k).astype(float)
    rng = np.random.default_rng(seed)
    # Multinomial draw counts = how often each cluster is drawn in a replicate.
    weights = rng.multinomial(k, np.full(k, 1.0 / k), size=int(n_boot)).astype(float)
    means = (weights @ sums) / (weights @ counts)
    lo, hi = np.quantile(means, [alpha / 2.0, 1.0 - alpha / 2.0])
    return float(lo), float(hi)


# --------------------------------------------------------------------------- permutation test

_STATISTICS: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    # Vectorised over splits: a (m, n_a) and b (m, n_b) -> (m,)
    "mean_diff": lambda a, b: a.mean(axis=1) - b.mean(axis=1),
    "median_diff": lambda a, b: np.median(a, axis=1) - np.median(b, axis=1),
}


def min_attainable_p(n_a: int, n_b: int, *, alternative: str = "two-sided") -> float:
    """Smallest p an exact permutation test of group sizes ``n_a``, ``n_b`` can return.

    The observed split is one of C(n_a + n_b, n_a) equally likely splits, so no p can
    fall below 1/C -- 1/15 = 0.067 for 2 against 4 (the paper's point).  With equal
    group sizes a two-sided test also counts the mirrored split, doubling it.
    """
    if n_a < 1 or n_b < 1:
        raise StatsInputError(f"both groups need at least one value; got sizes {n_a}, {n_b}")
    total = math.comb(n_a + n_b, n_a)
    mirrored = alternative == "two-sided" and n_a == n_b
    return (2.0 if mirrored else 1.0) / total


def exact_permutation_test(
    group_a,
    group_b,
    *,
    statistic: str = "mean_diff",
    alternative: str = "two-sided",
) -> float:
    """Exact permutation p-value for a difference between two small groups.

    Enumerates every way to split the pooled values into groups of the original sizes
    (no Monte Carlo), computes ``statistic`` (a - b) on each, and returns the share of
    splits at least as extreme as the observed one (the observed split included, so
    p >= ``min_attainable_p``).  ``alternative``: "two-sided" (|T| >= |T_obs|),
    "greater" (T >= T_obs), "less" (T <= T_obs).  A relative tolerance of 1e-12
    counts ties from floating-point rounding as ties.
    """
    a = _vector("group_a", group_a)
    b = _vector("group_b", group_b)
    if statistic not in _STATISTICS:
        raise StatsInputError(f"statistic must be one of {sorted(_STATISTICS)}; got {statistic!r}")
    if alternative not in ("two-sided", "greater", "less"):
        raise StatsInputError(f"alternative must be 'two-sided', 'greater' or 'less'; got {alternative!r}")
    n_a, n_b = a.size, b.size
    n_splits = math.comb(n_a + n_b, n_a)
    if n_splits > MAX_PERMUTATION_SPLITS:
        raise StatsInputError(
            f"exact enumeration needs {n_splits} splits (> {MAX_PERMUTATION_SPLITS}); groups of "
            f"{n_a} and {n_b} are too large for an exact test"
        )
    pooled = np.concatenate([a, b])
    idx = np.arange(pooled.size)
    combos = np.array(list(itertools.combinations(idx, n_a)), dtype=np.intp)
    mask = np.zeros((combos.shape[0], pooled.size), dtype=bool)
    mask[np.arange(combos.shape[0])[:, None], combos] = True
    # Each row's complement in index order; boolean indexing keeps the row structure.
    rest = np.broadcast_to(idx, mask.shape)[~mask].reshape(combos.shape[0], n_b)
    fn = _STATISTICS[statistic]
    t_all = fn(pooled[combos], pooled[rest])
    t_obs = float(fn(a[None, :], b[None, :])[0])
    tol = 1e-12 * max(1.0, abs(t_obs))
    if alternative == "two-sided":
        extreme = np.abs(t_all) >= abs(t_obs) - tol
    elif alternative == "greater":
        extreme = t_all >= t_obs - tol
    else:
        extreme = t_all <= t_obs + tol
    return float(extreme.sum()) / n_splits


# --------------------------------------------------------------------------- association, overlap


def pearson_r(x, y) -> float:
    """Pearson correlation of two equal-length samples (n >= 2).

    Returns NaN when either sample is constant (the correlation is undefined); callers
    that write JSON should map NaN to null.
    """
    xa = _vector("x", x, min_len=2)
    ya = _vector("y", y, min_len=2)
    if xa.size != ya.size:
        raise StatsInputError(f"x and y must have equal length; got {xa.size} and {ya.size}")
    dx, dy = xa - xa.mean(), ya - ya.mean()
    sxx, syy = float(dx @ dx), float(dy @ dy)
    if sxx == 0.0 or syy == 0.0:
        return float("nan")
    return float(np.clip((dx @ dy) / math.sqrt(sxx * syy), -1.0, 1.0))


def overlap_fraction(test_values, train_values, *, lo_pct: float = 5.0, hi_pct: float = 95.0) -> float:
    """Share of ``test_values`` inside the [lo_pct, hi_pct] percentile range of ``train_values``.

    The paper's hand-scale overlap: how much of the test session's hand-scale
    (palm-length) distribution the training session covered.  Percentiles use numpy's
    default linear interpolation; both bounds are inclusive.
    """
    t = _vector("test_values", test_values)
    tr = _vector("train_values", train_values)
    if not (0.0 <= lo_pct < hi_pct <= 100.0):
        raise StatsInputError(f"need 0 <= lo_pct < hi_pct <= 100; got {lo_pct}, {hi_pct}")
    lo, hi = np.percentile(tr, [lo_pct, hi_pct])
    return float(np.mean((t >= lo) & (t <= hi)))


# --------------------------------------------------------------------------- verification


def _scores(genuine, impostor) -> tuple[np.ndarray, np.ndarray]:
    return _vector("genuine", genuine), _vector("impostor", impostor)


def det_curve(genuine, impostor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """FMR and FNMR at every distinct score used as a threshold (accept if score >= t).

    Returns ``(fmr, fnmr, thresholds)`` with thresholds ascending: every distinct
    genuine or impostor score, then ``+inf`` (accept nothing: FMR 0, FNMR 1).  FMR is
    non-increasing and FNMR non-decreasing along the arrays.
    """
    g, i = _scores(genuine, impostor)
    thresholds = np.append(np.unique(np.concatenate([g, i])), np.inf)
    gs, is_ = np.sort(g), np.sort(i)
    # count(scores >= t) = n - searchsorted(sorted, t, 'left')
    fmr = (i.size - np.searchsorted(is_, thresholds, side="left")) / i.size
    fnmr = np.searchsorted(gs, thresholds, side="left") / g.size
    return fmr, fnmr, thresholds


def eer(genuine, impostor) -> tuple[float, float]:
    """Equal error rate and its threshold.

    Over the thresholds of :func:`det_curve`, take the one where |FMR - FNMR| is
    smallest (the lowest such threshold on ties) and report the mean of FMR and FNMR
    there -- the usual discrete EER.  Perfectly separated scores give EER 0 at the
    lowest genuine score.
    """
    fmr, fnmr, thr = det_curve(genuine, impostor)
    k = int(np.argmin(np.abs(fmr - fnmr)))
    return float((fmr[k] + fnmr[k]) / 2.0), float(thr[k])


def fnmr_at_fmr(genuine, impostor, fmr: float) -> tuple[float, float] | None:
    """Lowest FNMR whose threshold keeps FMR <= ``fmr``, with that threshold.

    Returns None when the impostor set cannot resolve the target: with n impostor
    scores the smallest non-zero FMR is 1/n, so a target below 1/n (other than an
    exact 0) would be reported from a rate the data cannot measure -- e.g. FMR 1e-3
    needs at least 1000 impostor scores.  ``fmr == 0`` is resolvable (accept nothing
    any impostor reached).  The threshold is the smallest value for which at most
    floor(fmr * n) impostor scores reach it (just above the next impostor score).
    """
    g, i = _scores(genuine, impostor)
    if not (0.0 <= fmr <= 1.0):
        raise StatsInputError(f"fmr must be in [0, 1]; got {fmr!r}")
    n = i.size
    if 0.0 < fmr < 1.0 / n:
        return None
    allowed = int(math.floor(fmr * n + 1e-9))  # false accepts permitted
    if allowed >= n:
        thr = float(min(g.min(), i.min()))  # accept everything
    else:
        desc = np.sort(i)[::-1]
        thr = float(np.nextafter(desc[allowed], np.inf))
    fnmr = float(np.mean(g < thr))
    return fnmr, thr
