"""Statistics of sweep results: AUC (Mann–Whitney), ROC, cluster-bootstrap CIs, Spearman ρ.

* AUC through the Mann–Whitney rank statistic, ties counted one half (Hanley & McNeil
  1982): ``AUC = (R_pos − n_pos (n_pos + 1) / 2) / (n_pos n_neg)`` with average ranks;
  undefined (NaN, reported as such) when only one class is present. Bootstrap AUCs come
  from the resamples' multiplicities (:func:`weighted_auc`, one sort for all of them).
* 95 % bootstrap CIs (percentile method, Efron & Tibshirani 1993) from seeded Generators;
  hold rates are resampled by grasp (cluster bootstrap: a grasp's trials are correlated).
* Spearman ρ (Pearson of average ranks, as scipy.stats.spearmanr) between a predictor and
  each grasp's hold rate. Ranks are computed here with numpy: importing scipy.stats
  costs 1–4 s, more than every statistic of a report together.
* Paired bootstrap of a difference between two predictors: the same resampled grasps score
  both (their correlation cancels); :func:`paired_auc_difference` for AUCs, and
  :func:`resampled_spearman` / :func:`resampled_auc` give the statistic of every resample.

The report (harness.report) formats and plots these numbers and the sweep's summary.csv
(harness.experiment.merge) uses them too, so they live in core, below both.
"""

from __future__ import annotations

import math

import numpy as np

from harness.core.seeds import stable_key

REPORT_SEED = 20260
BOOTSTRAP = 1000


def average_ranks(x) -> np.ndarray:
    """1-based ranks of ``x`` with ties given their average rank (scipy's rankdata)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return np.zeros(0)
    order = np.argsort(x, kind="stable")
    xs = x[order]
    starts = np.r_[0, np.flatnonzero(np.diff(xs) != 0) + 1]
    ends = np.r_[starts[1:], len(xs)]
    avg = (starts + ends + 1) / 2.0          # mean of ranks starts+1 .. ends
    r = np.empty(len(x))
    r[order] = np.repeat(avg, ends - starts)
    return r


def resample_ranks(x, idx) -> np.ndarray:
    """Average ranks within each bootstrap resample ``x[idx]`` (B, m), without sorting any
    resample: per resample the cumulative multiplicity of the sorted distinct values
    gives each value its rank (below + (tied + 1) / 2)."""
    x = np.asarray(x, dtype=float)
    idx = np.asarray(idx)
    u, inv = np.unique(x, return_inverse=True)
    w = counts_of(inv.reshape(-1)[idx], len(u))          # (B, G) multiplicity per value
    below = np.cumsum(w, axis=1) - w
    rank_g = below + (w + 1) / 2.0
    return np.take_along_axis(rank_g, inv.reshape(-1)[idx], axis=1)


def auc(scores, labels) -> float:
    """Area under the ROC curve of ``scores`` for binary ``labels`` (NaN if one class)."""
    s = np.asarray(scores, dtype=float)
    y = np.asarray(labels, dtype=bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return math.nan
    r = average_ranks(s)
    return float((r[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def resample_counts(n: int, rng: np.random.Generator, n_boot: int = BOOTSTRAP
                    ) -> np.ndarray:
    """(n_boot, n) int32: how often each of ``n`` items is drawn in each bootstrap resample
    (the multiplicities of ``rng.integers(0, n, (n_boot, n))``, so the same Generator state
    gives the same resamples as index matrices do)."""
    idx = rng.integers(0, n, size=(n_boot, n))
    return counts_of(idx, n)


def counts_of(idx: np.ndarray, n: int) -> np.ndarray:
    """(B, n) multiplicities of the resample index matrix ``idx`` (B, m)."""
    b = idx.shape[0]
    flat = (idx + n * np.arange(b)[:, None]).ravel()
    return np.bincount(flat, minlength=b * n).reshape(b, n).astype(np.int32)


def weighted_auc(scores, labels, w: np.ndarray) -> np.ndarray:
    """AUC of every resample given by multiplicities ``w`` (B, n), NaN where a resample
    has one class only.

    Mann–Whitney with ties one half, without ranking any resample: the negatives are
    sorted once; per resample a cumulative sum of their weights gives, for each positive,
    the negative weight below its score and tied with it (searchsorted positions), so
    ``U = Σ_pos w_i (below_i + tied_i / 2)``. O(B·n) where rankdata on (B, n) costs
    O(B·n log n) and ~10× more here.
    """
    s = np.asarray(scores, dtype=float)
    y = np.asarray(labels, dtype=bool)
    w = np.asarray(w)
    sp, sn = s[y], s[~y]
    on = np.argsort(sn, kind="stable")
    sn = sn[on]
    wn = w[:, np.flatnonzero(~y)[on]]
    wp = w[:, np.flatnonzero(y)]
    cn = np.zeros((w.shape[0], len(sn) + 1), dtype=np.int64)
    np.cumsum(wn, axis=1, out=cn[:, 1:])
    lo, hi = np.searchsorted(sn, sp, "left"), np.searchsorted(sn, sp, "right")
    u2 = np.einsum("bi,bi->b", wp, cn[:, lo] + cn[:, hi])  # 2 U: below + (below + tied)
    n_pos, n_neg = wp.sum(1), cn[:, -1]
    with np.errstate(invalid="ignore", divide="ignore"):
        a = 0.5 * u2 / (n_pos * n_neg)
    return np.where((n_pos > 0) & (n_neg > 0), a, np.nan)


def auc_bootstrap_ci(scores, labels, rng: np.random.Generator, n_boot: int = BOOTSTRAP,
                     level: float = 0.95, counts: np.ndarray | None = None
                     ) -> tuple[float, float]:
    """Percentile bootstrap CI of :func:`auc`; resamples with one class only are skipped.
    ``counts`` (B, n) reuses given resamples (paired statistics share them)."""
    s = np.asarray(scores, dtype=float)
    y = np.asarray(labels, dtype=bool)
    if len(s) < 2 or y.all() or not y.any():
        return math.nan, math.nan
    w = counts if counts is not None else resample_counts(len(s), rng, n_boot)
    a = weighted_auc(s, y, w)
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return math.nan, math.nan
    q = (1 - level) / 2
    return float(np.quantile(a, q)), float(np.quantile(a, 1 - q))


def roc_curve(scores, labels) -> tuple[np.ndarray, np.ndarray]:
    """(fpr, tpr) over every distinct threshold, from (0, 0) to (1, 1)."""
    s = np.asarray(scores, dtype=float)
    y = np.asarray(labels, dtype=bool)
    order = np.argsort(-s, kind="stable")
    s, y = s[order], y[order]
    last = np.r_[np.flatnonzero(np.diff(s) != 0), len(s) - 1] if len(s) else np.zeros(0, int)
    tp = np.cumsum(y)[last]
    fp = np.cumsum(~y)[last]
    tpr = np.r_[0.0, tp / max(y.sum(), 1)]
    fpr = np.r_[0.0, fp / max((~y).sum(), 1)]
    return fpr, tpr


def cluster_bootstrap_ci(successes, trials, rng: np.random.Generator,
                         n_boot: int = BOOTSTRAP, level: float = 0.95) -> tuple[float, float]:
    """CI of sum(successes)/sum(trials), resampling clusters (grasps) with replacement."""
    k = np.asarray(successes, dtype=float)
    n = np.asarray(trials, dtype=float)
    keep = n > 0
    k, n = k[keep], n[keep]
    if len(n) == 0:
        return math.nan, math.nan
    idx = rng.integers(0, len(n), size=(n_boot, len(n)))
    rates = k[idx].sum(1) / n[idx].sum(1)
    q = (1 - level) / 2
    return float(np.quantile(rates, q)), float(np.quantile(rates, 1 - q))


def spearman(x, y) -> float:
    """Spearman ρ (NaN when either side is constant or fewer than 3 points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    rx, ry = average_ranks(x), average_ranks(y)
    rx -= rx.mean()
    ry -= ry.mean()
    return float(np.clip((rx @ ry) / math.sqrt((rx @ rx) * (ry @ ry)), -1.0, 1.0))


def binned_hold_rate(eps, successes, trials, rng: np.random.Generator, n_bins: int = 5):
    """Hold rate per ε quantile bin: list of (eps_mid, rate, lo, hi, grasps)."""
    e = np.asarray(eps, float)
    k = np.asarray(successes, float)
    n = np.asarray(trials, float)
    if len(e) == 0:
        return []
    edges = np.unique(np.quantile(e, np.linspace(0, 1, n_bins + 1)))
    if len(edges) < 2:
        edges = np.array([e.min(), e.min() + 1e-12])
    which = np.clip(np.searchsorted(edges, e, side="right") - 1, 0, len(edges) - 2)
    out = []
    for b in range(len(edges) - 1):
        m = which == b
        if not m.any() or n[m].sum() == 0:
            continue
        lo, hi = cluster_bootstrap_ci(k[m], n[m], rng)
        out.append((float(np.median(e[m])), float(k[m].sum() / n[m].sum()), lo, hi,
                    int(m.sum())))
    return out


def seeded_rng(tag: str, seed: int = REPORT_SEED) -> np.random.Generator:
    """A Generator for the statistic named ``tag`` (the same in every process)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=stable_key(tag)))


def resampled_spearman(x, y, idx) -> np.ndarray:
    """Spearman ρ of every bootstrap resample ``idx`` (B, n): Pearson of the ranks."""
    rx, ry = resample_ranks(x, idx), resample_ranks(y, idx)
    rx -= rx.mean(1, keepdims=True)
    ry -= ry.mean(1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (rx * ry).sum(1) / np.sqrt((rx ** 2).sum(1) * (ry ** 2).sum(1))


def resampled_auc(s, y, idx) -> np.ndarray:
    """AUC of every bootstrap resample ``idx`` (B, n) (NaN where one class only)."""
    s, y = np.asarray(s, float), np.asarray(y, bool)
    return weighted_auc(s, y, counts_of(np.asarray(idx), len(s)))


def paired_auc_difference(s_a, s_b, labels, rng: np.random.Generator,
                          n_boot: int = BOOTSTRAP) -> tuple[float, float, float]:
    """AUC(a) − AUC(b) on the same grasps and its 95 % paired percentile bootstrap CI
    (each resample of grasps scores both predictors: their correlation cancels)."""
    a, b = np.asarray(s_a, float), np.asarray(s_b, float)
    y = np.asarray(labels, bool)
    d = auc(a, y) - auc(b, y)
    if len(y) < 2 or not math.isfinite(d):
        return d, math.nan, math.nan
    w = resample_counts(len(y), rng, n_boot)
    diff = weighted_auc(a, y, w) - weighted_auc(b, y, w)
    diff = diff[np.isfinite(diff)]
    if len(diff) < n_boot // 2:
        return d, math.nan, math.nan
    return float(d), float(np.quantile(diff, 0.025)), float(np.quantile(diff, 0.975))


def wilson_interval(k, n, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (Wilson 1927; 95 % default);
    (NaN, NaN) for n = 0. Stays inside [0, 1] and is sane at k = 0 or k = n."""
    k, n = float(k), float(n)
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # rounding can leave p a hair outside at k = 0 or k = n: the interval always holds p
    return max(0.0, min(p, mid - half)), min(1.0, max(p, mid + half))


def reliability_bins(prob, outcome, n_bins: int = 10) -> list[dict]:
    """Reliability diagram of a probability-valued predictor: ``n_bins`` equal-width bins
    of [0, 1] (the last one closed, so P = 1 lands in it); per non-empty bin the mean
    predicted probability (x), the observed frequency of ``outcome`` (y) with its Wilson
    95 % interval, and n."""
    p = np.asarray(prob, float)
    y = np.asarray(outcome, bool)
    ok = np.isfinite(p)
    p, y = np.clip(p[ok], 0.0, 1.0), y[ok]
    which = np.minimum((p * n_bins).astype(int), n_bins - 1)
    out = []
    for b in range(n_bins):
        m = which == b
        if not m.any():
            continue
        k, n = int(y[m].sum()), int(m.sum())
        lo, hi = wilson_interval(k, n)
        out.append({"bin": [b / n_bins, (b + 1) / n_bins], "mean_predicted": float(p[m].mean()),
                    "observed": k / n, "ci": [lo, hi], "n": n})
    return out
