"""Hold statistics of one population: hold rate (trials pooled, cluster-bootstrap CI by
grasp), held in every disturbance, and force closure against it."""

from __future__ import annotations

import math

import numpy as np

from harness.core.stats import cluster_bootstrap_ci, seeded_rng
from harness.report.tables import TRIALS_COLUMN
from harness.report.values import num


def hold_summary(d, pop: str, tag: str) -> dict:
    """Hold rate (pooled trials, cluster-bootstrap CI by grasp) and held-in-all."""
    tcol = TRIALS_COLUMN[pop]
    k, n = d["trials_held"].to_numpy(float), d[tcol].to_numpy(float)
    lo, hi = cluster_bootstrap_ci(k, n, seeded_rng(tag)) if len(d) else (math.nan, math.nan)
    y = d["held_all"].to_numpy(float)
    h_ci = cluster_bootstrap_ci(y, np.ones(len(y)), seeded_rng(tag + "|held_all")) if len(y) \
        else (math.nan, math.nan)
    return {"grasps": int(len(d)), "trials": int(n.sum()), "trials_held": int(k.sum()),
            "hold_rate": num(k.sum() / n.sum()) if n.sum() else None,
            "hold_rate_ci": [num(lo), num(hi)], "held_all": int(d["held_all"].sum()),
            "held_all_ratio": num(float(d["held_all"].mean())) if len(d) else None,
            "held_all_ratio_ci": [num(h_ci[0]), num(h_ci[1])]}


def confusion(d) -> dict:
    fc, y = d["force_closure"].to_numpy(bool), d["held_all"].to_numpy(bool)
    return {"fc_held": int((fc & y).sum()), "fc_not_held": int((fc & ~y).sum()),
            "not_fc_held": int((~fc & y).sum()), "not_fc_not_held": int((~fc & ~y).sum())}
