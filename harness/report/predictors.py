"""Which score predicts the simulated hold: AUC of held-in-all with bootstrap CIs and
Spearman ρ per predictor x population x scope, the best predictor with the paired CI of
its lead, and the predictors that carry no information (constant, or ranking as another).

Statistics from :mod:`harness.core.stats` (Mann–Whitney AUC, percentile bootstrap
CIs from seeded Generators, paired bootstrap of a difference).
"""

from __future__ import annotations

import math

import numpy as np

from harness.core.stats import (
    auc,
    paired_auc_difference,
    resample_counts,
    seeded_rng,
    spearman,
    weighted_auc,
)
from harness.report.tables import (
    POPULATIONS,
    PREDICTORS,
    PROBABILITY_PREDICTORS,
    RATE_COLUMN,
    as_float,
    population,
    predictors_present,
)
from harness.report.values import num


def _scopes(d) -> list[tuple[str, object]]:
    out = [("pooled", d), ("fc_only", d[d["force_closure"]])]
    for s in dict.fromkeys(d["strategy"]) if "strategy" in d else []:
        out.append((f"strategy:{s}", d[d["strategy"] == s]))
    return out


def predictor_rows(g, predictors: tuple[str, ...] | None = None) -> list[dict]:
    """AUC (label ``held_all``) with 95 % bootstrap CI, and Spearman ρ against the
    grasp's hold rate, for every predictor column x population (end to end, settled) x
    scope (``pooled``, ``fc_only``: force-closure grasps, ``strategy:<name>``).

    ``g`` is :func:`prepare_grasps` output. Rows with a non-finite predictor value are
    left out of that predictor's numbers and counted in ``n_missing`` (never silently).
    """
    cols = list(predictors) if predictors is not None else predictors_present(g)
    rows = []
    for pop in POPULATIONS:
        for scope, d in _scopes(population(g, pop)):
            y_all = d["held_all"].to_numpy(bool)
            rate_all = d[RATE_COLUMN[pop]].to_numpy(float)
            # one resample matrix per (population, scope), shared by its predictors
            w_all = resample_counts(len(d), seeded_rng(f"auc|{pop}|{scope}")) if len(d) else None
            for col in cols:
                s = as_float(d[col]).to_numpy() if col in d else np.full(len(d), np.nan)
                ok = np.isfinite(s)
                s, y, rate = s[ok], y_all[ok], rate_all[ok]
                a = auc(s, y)
                lo = hi = math.nan
                if math.isfinite(a) and len(s) >= 2:
                    if np.ptp(s) == 0:
                        lo = hi = 0.5  # every resample with both classes ties at 0.5
                    else:
                        boot = weighted_auc(s, y, w_all[:, ok])
                        boot = boot[np.isfinite(boot)]
                        if len(boot):
                            lo, hi = np.quantile(boot, [0.025, 0.975])
                rows.append({"population": pop, "scope": scope, "predictor": col,
                             "n": int(len(s)), "n_held": int(y.sum()),
                             "n_missing": int((~ok).sum()), "auc": num(a),
                             "ci": [num(lo), num(hi)],
                             "spearman": num(spearman(s, rate)),
                             "constant": bool(len(s) > 0 and np.ptp(s) == 0),
                             "note": _auc_note(a, s, y, col, int((~ok).sum()))})
    return rows


def _auc_note(a: float, s, y, col: str, missing: int) -> str:
    notes = []
    if not len(s):
        notes.append("no grasps")
    elif not math.isfinite(a):
        notes.append("undefined: every grasp held in every disturbance" if y.all() else
                     "undefined: no grasp held in every disturbance")
    elif np.ptp(s) == 0:
        notes.append(f"constant predictor ({col} = {s[0]:g} for every grasp): AUC 0.5 "
                     "by ties")
    if missing:
        notes.append(f"{missing} grasps without a value left out")
    return "; ".join(notes)


def best_predictor(g, rows: list[dict], pop: str, scope: str) -> dict:
    """The predictor with the highest AUC in (population, scope), the runner-up, and the
    paired bootstrap CI of their AUC difference (``decided`` when it excludes 0)."""
    cand = [r for r in rows if r["population"] == pop and r["scope"] == scope
            and r["auc"] is not None and not r["note"].startswith("constant")]
    cand.sort(key=lambda r: (-r["auc"], PREDICTORS.index(r["predictor"])
                             if r["predictor"] in PREDICTORS else 99))
    out: dict = {"population": pop, "scope": scope,
                 "ranking": [[r["predictor"], r["auc"]] for r in cand]}
    if not cand:
        out["note"] = "no predictor with a defined AUC"
        return out
    out["best"], out["best_auc"], out["best_ci"] = cand[0]["predictor"], cand[0]["auc"], \
        cand[0]["ci"]
    if len(cand) < 2:
        out["note"] = "only one predictor with a defined AUC"
        return out
    second = cand[1]
    d = [d for name, d in _scopes(population(g, pop)) if name == scope][0]
    a, b = as_float(d[cand[0]["predictor"]]).to_numpy(), \
        as_float(d[second["predictor"]]).to_numpy()
    ok = np.isfinite(a) & np.isfinite(b)
    diff, lo, hi = paired_auc_difference(
        a[ok], b[ok], d["held_all"].to_numpy(bool)[ok],
        seeded_rng(f"auc-diff|{pop}|{scope}|{cand[0]['predictor']}|{second['predictor']}"))
    out.update({"runner_up": second["predictor"], "runner_up_auc": second["auc"],
                "runner_up_ci": second["ci"], "difference": num(diff),
                "difference_ci": [num(lo), num(hi)], "paired_grasps": int(ok.sum()),
                "decided": bool(math.isfinite(lo) and (lo > 0 or hi < 0))})
    return out


def constant_predictors(rows: list[dict]) -> dict[str, list[str]]:
    """{predictor: ["population|scope", ...]} where it takes one value on every grasp
    (its AUC is 0.5 by ties there: no information, left out of the ranking)."""
    out: dict[str, list[str]] = {}
    for r in rows:
        if r.get("constant") and r["n"]:
            out.setdefault(r["predictor"], []).append(f"{r['population']}|{r['scope']}")
    return out


def identical_predictors(d, cols: list[str]) -> dict[str, str]:
    """{predictor: an earlier predictor that ranks the grasps of ``d`` exactly as it does}
    (same average ranks: the same ROC curve and AUC, e.g. FC (circular) = FC when no grasp
    is FC with one cone model only)."""
    from harness.core.stats import average_ranks
    ranks = {}
    out = {}
    for c in cols:
        x = as_float(d[c]).to_numpy()
        if not len(x) or not np.isfinite(x).all():
            continue
        r = average_ranks(x)
        twin = next((k for k, v in ranks.items() if np.array_equal(v, r)), None)
        if twin is not None:
            out[c] = twin
        else:
            ranks[c] = r
    return out


def reliability(g, n_bins: int = 10) -> dict:
    """Reliability diagram data of each probability-valued predictor present (P(FC)):
    per population, equal-width bins with the mean predicted probability, the observed
    held-in-all frequency (Wilson 95 % CI) and n (:func:`~harness.core.stats.
    reliability_bins`)."""
    from harness.core.stats import reliability_bins
    out = {}
    for c in PROBABILITY_PREDICTORS:
        if c not in predictors_present(g):
            continue
        out[c] = {}
        for pop in POPULATIONS:
            d = population(g, pop)
            out[c][pop] = reliability_bins(as_float(d[c]).to_numpy(),
                                           d["held_all"].to_numpy(bool), n_bins)
    return out
