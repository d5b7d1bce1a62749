"""Which metric predicts the hold probability under execution noise (trials.csv has
``execution``; grasps.csv ``hold_probability``, harness.experiment.execution_outcomes).

Two outcomes per grasp, over its K executions:

* ``hold_probability``: held executions / settled executions, over the grasps with at
  least one settled execution (a never-settled execution is its own outcome);
* ``end_to_end``: held executions / all executions (a never-settled execution counts as
  not held; labelled so, as the report's end-to-end population).

Per metric and outcome: Spearman ρ between the metric and the outcome (uses the whole
graded outcome), and the AUC of the metric for "holds more often than not" (outcome >=
``AUC_THRESHOLD``: the majority threshold, the one cut that needs no tuning; ties in the
outcome at 0.5 count as positive), each with a 95 % percentile bootstrap CI over grasps
(1000 resamples shared by the metrics of an outcome, so their CIs are comparable).
"""

from __future__ import annotations

import math

import numpy as np

from harness.analytic import metric_registry as registry
from harness.core.stats import (
    BOOTSTRAP,
    auc,
    resampled_auc,
    resampled_spearman,
    seeded_rng,
    spearman,
)
from harness.report.tables import as_float
from harness.report.values import ci_text, metric_label, num, num_text

# The metrics the table ranks (those present with a finite value are used): the
# registry's score and probability predictors in its execution_rank order.
EXECUTION_METRICS = registry.View(registry.execution_predictors)
OUTCOMES = ("hold_probability", "end_to_end")
AUC_THRESHOLD = 0.5


def outcome_values(g, outcome: str) -> np.ndarray:
    """The per-grasp outcome (NaN where undefined) of grasps.csv rows ``g``."""
    if outcome == "hold_probability":
        return as_float(g["hold_probability"]).to_numpy(float)
    n, k = (as_float(g[c]).to_numpy(float) for c in ("executions", "executions_held"))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, k / n, np.nan)


def _ci(values: np.ndarray) -> list:
    v = values[np.isfinite(values)]
    if len(v) < BOOTSTRAP // 2:
        return [None, None]
    lo, hi = np.quantile(v, [0.025, 0.975])
    return [num(lo), num(hi)]


def execution_predictor_rows(g, metrics=None, tag: str = "execution") -> list[dict]:
    """One row per outcome x metric: n, n_positive, spearman (+ ci), auc (+ ci), note.

    ``g``: grasps.csv rows with the execution outcome columns; ``metrics``: the columns to
    rank (default: ``EXECUTION_METRICS`` present); ``tag`` seeds the resamples."""
    if "hold_probability" not in g:
        return []
    cols = [c for c in (metrics or EXECUTION_METRICS)
            if c in g and np.isfinite(as_float(g[c])).any()]
    rows = []
    for outcome in OUTCOMES:
        y_all = outcome_values(g, outcome)
        for col in cols:
            s = as_float(g[col]).to_numpy(float)
            ok = np.isfinite(s) & np.isfinite(y_all)
            s, y = s[ok], y_all[ok]
            pos = y >= AUC_THRESHOLD
            row = {"outcome": outcome, "metric": col, "n": int(len(s)),
                   "n_positive": int(pos.sum()), "spearman": None, "spearman_ci": [None, None],
                   "auc": None, "auc_ci": [None, None], "note": ""}
            if len(s) >= 3:
                # the same resampled grasps for every metric of this outcome
                idx = seeded_rng(f"{tag}|{outcome}|{int(ok.sum())}").integers(
                    0, len(s), size=(BOOTSTRAP, len(s)))
                row["spearman"] = num(spearman(s, y))
                if row["spearman"] is not None:
                    row["spearman_ci"] = _ci(resampled_spearman(s, y, idx))
                row["auc"] = num(auc(s, pos))
                if row["auc"] is not None:
                    row["auc_ci"] = _ci(resampled_auc(s, pos, idx))
            if row["auc"] is None:
                row["note"] = ("fewer than 3 grasps" if len(s) < 3 else
                               "AUC undefined: one class only" if math.isnan(auc(s, pos))
                               else "")
            rows.append(row)
    return rows


def execution_table(rows: list[dict], title: str = "") -> list[str]:
    """Markdown lines of :func:`execution_predictor_rows` (one row per metric)."""
    if not rows:
        return []
    by = {(r["outcome"], r["metric"]): r for r in rows}
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    n = {o: max((r["n"] for r in rows if r["outcome"] == o), default=0) for o in OUTCOMES}
    pos = {o: max((r["n_positive"] for r in rows if r["outcome"] == o), default=0)
           for o in OUTCOMES}
    out = [title] if title else []
    out += ["| metric | ρ hold probability | AUC hold prob. >= 0.5 | ρ end to end | "
            "AUC end to end >= 0.5 |", "|---|---|---|---|---|"]
    for m in metrics:
        cells = []
        for o in OUTCOMES:
            r = by.get((o, m))
            if r is None:
                cells += ["n/a", "n/a"]
                continue
            cells.append(f"{num_text(r['spearman'])} {ci_text(r['spearman_ci'])}")
            cells.append(f"{num_text(r['auc'])} {ci_text(r['auc_ci'])}")
        out.append(f"| {metric_label(m)} | " + " | ".join(cells) + " |")
    out += ["", f"Hold probability: {n['hold_probability']} grasps with a settled "
            f"execution, {pos['hold_probability']} held in at least half of them; end to "
            f"end: {n['end_to_end']} grasps, {pos['end_to_end']} held in at least half of "
            "all their executions.", ""]
    return out


def execution_section(nums: dict) -> list[str]:
    """report.md's section (empty for a sweep without execution noise)."""
    rows = nums.get("execution_predictors") or []
    if not rows:
        return []
    return execution_table(rows, "## Which metric predicts the hold probability under "
                                 "execution noise\n\n"
                                 "Each grasp was executed K times with execution noise "
                                 "(docs/protocol.md, \"Execution noise\"). Hold probability "
                                 "= held / settled executions (a never-settled execution is "
                                 "its own outcome); end to end = held / all executions. "
                                 "Spearman ρ and the AUC of 'held in at least half' with "
                                 "95 % bootstrap CIs (1000 resamples of grasps).\n")
