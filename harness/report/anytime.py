"""When each strategy's grasps come: time and iterations to the first FC grasp and to K
distinct FC grasps, surface coverage of the kept grasps (timings.csv, harness
.experiment.plan_records), and the anytime curve: ε of the best and of the median kept
grasp as a function of the planning budget, from grasps.csv ``found_iteration``.

The anytime curve of a task at budget b (iterations: concurrent points or random
candidates) takes its kept grasps found at iteration <= b: best(b) is their largest ε,
median(b) their median (0 while none is found: no grasp, nothing to hold with). The
kept grasps are a uniform subset of those returned, so each is the estimate, from one
seeded run, of what a planner stopped at b would keep; best(b) never decreases with b.
b runs over ``FRACTIONS`` of the strategy's configured iteration budget (config.toml
[planner] iterations / max_iterations; the largest iteration seen where the config has
none), so strategies whose iterations cost differently share an axis. ε is normalised per
object (harness.report.strategies.normalised_eps) to pool objects; report.json has the raw
ε_L1 per strategy and object too.
"""

from __future__ import annotations

import math

import numpy as np

from harness.core.stats import resample_counts, seeded_rng
from harness.report.strategies import eps_column, median_ci, normalised_eps
from harness.report.tables import as_float
from harness.report.values import num

FRACTIONS = (0.25, 0.5, 1.0)


def budgets(planner_cfg: dict, strategies: list[str], tm) -> dict[str, int | None]:
    """Each strategy's configured iteration budget (None where neither config.toml nor
    timings.csv says)."""
    per = planner_cfg.get("iterations") if isinstance(planner_cfg.get("iterations"), dict) \
        else {}
    default = planner_cfg.get("max_iterations")
    out: dict[str, int | None] = {}
    for s in strategies:
        b = per.get(s, default)
        if not (isinstance(b, int) and not isinstance(b, bool) and b > 0):
            c = as_float(tm.loc[tm["strategy"] == s, "candidates"]).to_numpy() \
                if len(tm) and "candidates" in tm else np.zeros(0)
            c = c[np.isfinite(c)]
            b = int(c.max()) if len(c) and c.max() > 0 else None
        out[s] = b
    return out


def _task_curves(it: np.ndarray, eps: np.ndarray, marks: list[int]) -> tuple[list, list]:
    """(best, median) ε of the grasps found by each budget in ``marks`` (0 before any)."""
    best, med = [], []
    for b in marks:
        e = eps[(it <= b) & np.isfinite(eps)]
        best.append(float(e.max()) if len(e) else 0.0)
        med.append(float(np.median(e)) if len(e) else 0.0)
    return best, med


def _mean_ci(x: np.ndarray, tag: str) -> list:
    if len(x) < 2:
        return [None, None]
    w = resample_counts(len(x), seeded_rng(tag))
    m = (w @ x) / w.sum(1)
    return [num(q) for q in np.quantile(m, [0.025, 0.975])]


def anytime_numbers(g, tm, planner_cfg: dict) -> dict:
    """{"fractions", "budgets", "strategies": {s: {"iterations": [...], "best": [mean
    over tasks], "best_ci": [...], "median": [...], "tasks": n}}, "by_object": {s: {o:
    {"best_eps": [...], "median_eps": [...]}}}, "column"}; {} without found_iteration."""
    if not len(g) or "found_iteration" not in g or "task_id" not in g:
        return {}
    col = eps_column(g)
    it_all = as_float(g["found_iteration"]).to_numpy()
    if col is None or not (np.isfinite(it_all) & (it_all >= 1)).any():
        return {}
    en = normalised_eps(g, col)
    raw = as_float(g[col]).to_numpy()
    strategies = list(dict.fromkeys(g["strategy"].astype(str)))
    bud = budgets(planner_cfg, strategies, tm)
    out: dict = {"fractions": list(FRACTIONS), "budgets": bud, "column": col,
                 "strategies": {}, "by_object": {}}
    task = g["task_id"].astype(str).to_numpy()
    strat = g["strategy"].astype(str).to_numpy()
    obj = g["object"].astype(str).to_numpy() if "object" in g else np.full(len(g), "")
    for s in strategies:
        if bud[s] is None:
            continue
        marks = [max(1, math.ceil(f * bud[s])) for f in FRACTIONS]
        best, med, per_obj = [], [], {}
        for t in dict.fromkeys(task[strat == s]):
            m = task == t
            b, md = _task_curves(it_all[m], en[m], marks)
            best.append(b)
            med.append(md)
            rb, rm = _task_curves(it_all[m], raw[m], marks)
            o = per_obj.setdefault(str(obj[m][0]), {"best": [], "median": []})
            o["best"].append(rb)
            o["median"].append(rm)
        best_a, med_a = np.array(best), np.array(med)
        out["strategies"][s] = {
            "iterations": marks, "tasks": len(best),
            "best": [num(v) for v in best_a.mean(0)],
            "best_ci": [_mean_ci(best_a[:, i], f"anytime|{s}|{i}")
                        for i in range(len(marks))],
            "median": [num(v) for v in med_a.mean(0)]}
        out["by_object"][s] = {o: {"best_eps": [num(v) for v in np.mean(d["best"], 0)],
                                   "median_eps": [num(v) for v in np.mean(d["median"], 0)]}
                               for o, d in per_obj.items()}
    return out


def first_grasp_numbers(tm) -> dict:
    """Per strategy, from timings.csv (absent columns: {}): the median over tasks of the
    planning time and iteration of the first FC grasp (95 % bootstrap CI of the time,
    tasks resampled; tasks that found none left out and counted), of the time to the K-th
    distinct FC grasp (tasks that reached K counted), and the mean coverage with its CI."""
    if not len(tm) or "first_fc_s" not in tm:
        return {}
    out = {}
    for s in dict.fromkeys(tm["strategy"].astype(str)):
        t = tm[tm["strategy"].astype(str) == s]
        first = as_float(t["first_fc_s"]).to_numpy()
        first_it = as_float(t["first_fc_iteration"]).to_numpy() \
            if "first_fc_iteration" in t else np.full(len(t), np.nan)
        kth = as_float(t["k_distinct_s"]).to_numpy() if "k_distinct_s" in t \
            else np.full(len(t), np.nan)
        kth_it = as_float(t["k_distinct_iteration"]).to_numpy() \
            if "k_distinct_iteration" in t else np.full(len(t), np.nan)
        k = as_float(t["distinct_k"]).to_numpy() if "distinct_k" in t else np.zeros(0)
        cov = as_float(t["coverage"]).to_numpy() if "coverage" in t else np.zeros(0)
        f, fi = first[np.isfinite(first)], first_it[np.isfinite(first_it)]
        kk, ki = kth[np.isfinite(kth)], kth_it[np.isfinite(kth_it)]
        cov = cov[np.isfinite(cov)]
        out[s] = {"tasks": int(len(t)), "tasks_with_fc": int(len(f)),
                  "first_fc_s": num(np.median(f)) if len(f) else None,
                  "first_fc_s_ci": median_ci(f, f"first-fc|{s}"),
                  "first_fc_iteration": num(np.median(fi)) if len(fi) else None,
                  "k": int(np.nanmax(k)) if len(k) and np.isfinite(k).any() else None,
                  "tasks_reaching_k": int(len(kk)),
                  "k_distinct_s": num(np.median(kk)) if len(kk) else None,
                  "k_distinct_s_ci": median_ci(kk, f"k-distinct|{s}"),
                  "k_distinct_iteration": num(np.median(ki)) if len(ki) else None,
                  "coverage": num(cov.mean()) if len(cov) else None,
                  "coverage_ci": _mean_ci(cov, f"coverage|{s}")}
    return out
