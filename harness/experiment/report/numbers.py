"""The report's numbers, from the sweep's tables: every figure report.md and report.json show.

Label and populations (issue 9: the settle gate must not act as the label): see
:mod:`harness.experiment.report`. Statistics come from :mod:`harness.experiment.stats`
(Mann–Whitney AUC, percentile bootstrap CIs from seeded Generators, cluster bootstrap of
hold rates by grasp, Spearman ρ, paired bootstrap of a difference) and the settle /
fidelity tables from :mod:`harness.experiment.fidelity`; this module applies them to
grasps.csv / trials.csv / timings.csv per population, scope, predictor and strategy.
"""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

import numpy as np

from harness.core.errors import HarnessError
from harness.experiment.stats import (
    BOOTSTRAP,
    auc,
    cluster_bootstrap_ci,
    paired_auc_difference,
    resample_counts,
    resampled_spearman,
    seeded_rng,
    spearman,
    weighted_auc,
)

# Every grasps.csv score column that can predict the hold (those present are used).
PREDICTORS = ("force_closure", "fc_exact", "eps_l1", "eps_l1_exact", "eps_linf",
              "eps_robust", "p_fc", "volume")
BINARY_PREDICTORS = ("force_closure", "fc_exact")
# Predictors whose value is a probability (a reliability diagram is meaningful for them).
PROBABILITY_PREDICTORS = ("p_fc",)
POPULATIONS = ("end_to_end", "settled")
# Per-grasp hold rate of each population (grasps.csv, harness.experiment.pipeline).
RATE_COLUMN = {"end_to_end": "hold_rate", "settled": "hold_rate_settled"}
TRIALS_COLUMN = {"end_to_end": "trials", "settled": "trials_disturbed"}
METRIC_LABEL = {"eps_l1": "ε_L1", "eps_l1_exact": "exact ε_L1",
                "eps_linf": "ε_Linf", "eps_robust": "robust ε_L1", "p_fc": "P(FC)",
                "volume": "GWS volume", "force_closure": "FC", "fc_exact": "FC (circular)"}


def _rng(tag: str) -> np.random.Generator:
    return seeded_rng(tag)


def load_tables(out_dir: str | Path) -> dict:
    """The sweep's CSV tables as DataFrames (empty for a table that is missing), and the
    CoACD warnings of its task markers (``tasks/<task_id>.json``) under ``markers``."""
    import pandas as pd
    out_dir = Path(out_dir)
    if not (out_dir / "grasps.csv").is_file():
        raise HarnessError(f"{out_dir}: no grasps.csv; give the results folder of a sweep "
                           "(harness run CONFIG writes results/<name>/)")
    t = {}
    for name in ("grasps", "trials", "summary", "timings", "task_errors"):
        p = out_dir / f"{name}.csv"
        t[name] = pd.read_csv(p) if p.is_file() and p.stat().st_size else pd.DataFrame()
    markers = []
    for p in sorted((out_dir / "tasks").glob("*.json")) if (out_dir / "tasks").is_dir() \
            else []:
        try:
            m = json.loads(p.read_text())
        except (OSError, ValueError):
            continue  # a marker being written: the sweep's own merge reports it
        markers.append({"object": m.get("object"), "task_id": m.get("task_id"),
                        "decomposition_warnings": m.get("decomposition_warnings") or []})
    t["markers"] = markers
    t["config"] = _raw_config(out_dir)
    return t


def _raw_config(out_dir: Path) -> dict:
    """config.toml as plain TOML (the few keys the numbers need: planner.max_grasps,
    metrics.metrics); {} when absent or unreadable (report_config names the problem)."""
    import tomllib
    try:
        return tomllib.loads((out_dir / "config.toml").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return {}


def _as_bool(col):
    """True-like values (True, 1, "True") -> True; NaN and anything else -> False: a
    missing outcome never counts as held."""
    if col.dtype == bool:
        return col
    return col.map(lambda v: v is True or (isinstance(v, (int, float, np.bool_, np.integer))
                                           and not isinstance(v, bool)
                                           and math.isfinite(float(v)) and float(v) == 1)
                   or (isinstance(v, str) and v.strip().lower() in ("true", "1", "1.0"))
                   ).astype(bool)


def _as_float(col):
    import pandas as pd
    if col.dtype == bool:
        return col.astype(float)
    if col.dtype == object:
        m = {"true": 1.0, "false": 0.0}
        col = col.map(lambda v: m.get(v.strip().lower(), v) if isinstance(v, str) else v)
    return pd.to_numeric(col, errors="coerce").astype(float)


def prepare_grasps(g):
    """grasps.csv with every outcome column the report needs, typed.

    Tables written before the settle outcome existed (no ``settled`` column) are read as
    "every shaken grasp settled" and ``settle_source`` says so in report.json.
    """
    g = g.copy()
    n = len(g)
    for c in ("trials", "trials_held"):
        g[c] = _as_float(g[c]).fillna(0).astype(int) if c in g else np.zeros(n, int)
    if "trials_disturbed" in g:
        g["trials_disturbed"] = _as_float(g["trials_disturbed"]).fillna(0).astype(int)
    if "settled" in g:
        g["settled"] = _as_bool(g["settled"])
    elif "trials_disturbed" in g:
        g["settled"] = g["trials_disturbed"] > 0
    else:
        g["settled"] = g["trials"] > 0
    if "trials_disturbed" not in g:
        g["trials_disturbed"] = np.where(g["settled"], g["trials"], 0)
    g["held_all"] = _as_bool(g["held_all"]) if "held_all" in g else \
        (g["trials"] > 0) & (g["trials_held"] == g["trials"])
    # recomputed from the counts (the same definitions as pipeline.add_outcomes), so a
    # column that disagrees with its counts cannot slip into a statistic
    t, d, h = (g[c].to_numpy(float) for c in ("trials", "trials_disturbed", "trials_held"))
    with np.errstate(invalid="ignore", divide="ignore"):
        g["hold_rate"] = np.where(t > 0, h / t, np.nan)
        g["hold_rate_settled"] = np.where(d > 0, h / d, np.nan)
    g["force_closure"] = _as_bool(g["force_closure"]) if "force_closure" in g else False
    return g


def population(g, name: str):
    """The shaken grasps of population ``name`` (``end_to_end`` | ``settled``)."""
    shaken = g[g["trials"] > 0]
    return shaken if name == "end_to_end" else shaken[shaken["settled"]]


def _predictors_present(g) -> list[str]:
    return [c for c in PREDICTORS if c in g and np.isfinite(_as_float(g[c])).any()]


def compute_numbers(tables: dict) -> dict:
    """Every number the report shows, from the tables (tests recompute them)."""
    from harness.experiment.fidelity import hold_stats, settle_table
    g = prepare_grasps(tables["grasps"])
    tm, tr = tables["timings"], tables["trials"]
    e2e, st = population(g, "end_to_end"), population(g, "settled")
    ctrl = _as_bool(tr["control"]) if "control" in tr else None
    nums: dict = {
        "tasks": int(len(tm)),
        "tasks_failed": int((tm["status"] != "ok").sum()) if len(tm) else 0,
        "grasps": int(len(g)), "grasps_shaken": int(len(e2e)),
        "grasps_settled": int(len(st)),
        "grasps_never_disturbed": int(len(e2e) - len(st)),
        "settle_source": "grasps.csv settled" if "settled" in tables["grasps"] else
        "no settled column: every shaken grasp taken as settled",
        "trials": int(len(tr)),
        "control_trials": int(ctrl.sum()) if ctrl is not None else 0,
        "fc_ratio": _num(float(g["force_closure"].mean())) if len(g) else None,
        "predictors_used": _predictors_present(g)}
    nums["hold"] = {p: _hold_summary(population(g, p), p, f"hold|{p}") for p in POPULATIONS}
    # kept at the top level for older readers of report.json (end to end)
    nums["hold_rate"] = nums["hold"]["end_to_end"]["hold_rate"]
    nums["held_all"] = nums["hold"]["end_to_end"]["held_all"]
    rows = predictor_rows(g)
    nums["predictor_rows"] = rows
    nums["predictors"] = {r["predictor"]: {k: r[k] for k in ("auc", "ci", "note", "n")}
                          | ({"spearman_hold_rate": r["spearman"]}
                             if r["predictor"] not in BINARY_PREDICTORS else {})
                          for r in rows
                          if r["population"] == "end_to_end" and r["scope"] == "pooled"}
    if not nums["predictors"]:
        nums["predictors"] = {c: {"auc": None, "ci": [None, None], "n": 0,
                                  "note": "no shaken grasps"} for c in ("eps_l1",)}
    nums["best_predictor"] = {f"{p}|{s}": best_predictor(g, rows, p, s)
                              for p in POPULATIONS for s in ("fc_only", "pooled")}
    nums["confusion"] = {p: _confusion(population(g, p)) for p in POPULATIONS}
    cfg = tables.get("config") or {}
    max_grasps = (cfg.get("planner") or {}).get("max_grasps")
    nums["max_grasps"] = int(max_grasps) if isinstance(max_grasps, int) and max_grasps > 0 \
        else None
    nums["strategies"] = strategy_rows(g, tm, nums["max_grasps"])
    nums["predictors_not_computed"] = [p for p in PREDICTORS
                                       if p not in nums["predictors_used"]]
    nums["predictors_all_nan"] = [p for p in nums["predictors_not_computed"]
                                  if p in tables["grasps"]]
    nums["metrics_config"] = list((cfg.get("metrics") or {}).get("metrics") or [])
    nums["constant_predictors"] = constant_predictors(rows)
    nums["identical_predictors"] = identical_predictors(population(g, "end_to_end"),
                                                        nums["predictors_used"])
    nums["reliability"] = reliability(g)
    if len(tr) and "grasp_id" in tr:
        settle = settle_table(tr, g)
        nums["settle_table"] = _records(settle)
        nums["never_disturbed_by_status"] = {
            c: int(settle[c].sum()) for c in settle.columns
            if c not in ("object", "strategy", "controller", "finger", "profile", "grasps",
                         "settled", "not_disturbed", "settled_ratio") and settle[c].sum() > 0}
        both = [hold_stats(g, tr, conditional=c) for c in (False, True)]
        nums["hold_by_group"] = _records(both[0]) + _records(both[1])
    else:
        nums["settle_table"], nums["never_disturbed_by_status"] = [], {}
        nums["hold_by_group"] = []
    nums["fidelity"] = _fidelity_numbers(tr)
    nums["decomposition_warnings"] = decomposition_warnings(tm, tables.get("markers", []))
    if len(g) and "break_magnitude" in tr and _as_float(tr["break_magnitude"]).notna().any():
        w = weakest_break(tr, g)
        nums["bisect"] = {"grasps": int(len(w)),
                          "spearman_eps_l1_weakest_break": _num(
                              spearman(w["eps_l1"], w["break_magnitude"]))}
        nums["break_predictors"] = break_predictor_rows(g, tr)
        nums["best_break_predictor"] = {s: best_break_predictor(g, tr, nums[
            "break_predictors"], s) for s in ("fc_only", "pooled")}
    nums["ramp_only"] = _ramp_only(tr)
    nums["losses"] = losses(g, tm, tables.get("task_errors"), nums.get("settle_table", []))
    nums["findings"] = findings(g, nums)
    return nums


def _ramp_only(tr) -> bool:
    """Every disturbance trial ramps until the grasp breaks: 'held' is no outcome then."""
    if not len(tr) or "profile" not in tr:
        return False
    rows = tr[~_as_bool(tr["control"])] if "control" in tr else tr
    return bool(len(rows)) and bool((rows["profile"].astype(str) == "ramp").all())


def _break_frame(g, tr, scope: str):
    """Per grasp of ``scope``: its weakest-direction break (grip units) and predictors."""
    key = ["task_id", "grasp_id"]
    w = weakest_break(tr, g)[key + ["break_magnitude"]]
    d = g.merge(w, on=key, how="inner")
    return d[d["force_closure"]] if scope == "fc_only" else d


def break_predictor_rows(g, tr) -> list[dict]:
    """Spearman ρ of every predictor vs each grasp's weakest-direction breaking magnitude
    (grasps that broke in some direction), pooled and among FC grasps, with a 95 %
    percentile bootstrap CI (grasps resampled, seeded). The ramp / bisect counterpart of
    the AUC table: with a ramp every trial ends broken, so the break is the outcome."""
    rows = []
    for scope in ("pooled", "fc_only"):
        d = _break_frame(g, tr, scope)
        brk = d["break_magnitude"].to_numpy(float)
        for col in _predictors_present(g):
            x = _as_float(d[col]).to_numpy()
            ok = np.isfinite(x) & np.isfinite(brk)
            rho = spearman(x[ok], brk[ok])
            lo = hi = math.nan
            if math.isfinite(rho):
                idx = _rng(f"break-rho|{scope}|{col}").integers(0, ok.sum(),
                                                               (BOOTSTRAP, int(ok.sum())))
                r = resampled_spearman(x[ok], brk[ok], idx)
                r = r[np.isfinite(r)]
                if len(r) >= BOOTSTRAP // 2:
                    lo, hi = np.quantile(r, [0.025, 0.975])
            rows.append({"scope": scope, "predictor": col, "n": int(ok.sum()),
                         "n_missing": int((~np.isfinite(x)).sum()), "spearman": _num(rho),
                         "ci": [_num(lo), _num(hi)],
                         "note": "" if math.isfinite(rho) else
                         "undefined (constant predictor or break, or < 3 grasps)"})
    return rows


def best_break_predictor(g, tr, rows: list[dict], scope: str) -> dict:
    """The predictor whose Spearman ρ with the weakest break is highest, the runner-up,
    and the paired bootstrap CI of the ρ difference (``decided`` when it excludes 0)."""
    cand = sorted((r for r in rows if r["scope"] == scope and r["spearman"] is not None),
                  key=lambda r: -r["spearman"])
    out: dict = {"scope": scope, "ranking": [[r["predictor"], r["spearman"]] for r in cand]}
    if len(cand) < 2:
        out["note"] = "fewer than two predictors with a defined ρ"
        if cand:
            out.update(best=cand[0]["predictor"], best_rho=cand[0]["spearman"],
                       best_ci=cand[0]["ci"])
        return out
    a, b = cand[0]["predictor"], cand[1]["predictor"]
    d = _break_frame(g, tr, scope)
    xa, xb = _as_float(d[a]).to_numpy(), _as_float(d[b]).to_numpy()
    brk = d["break_magnitude"].to_numpy(float)
    ok = np.isfinite(xa) & np.isfinite(xb) & np.isfinite(brk)
    diff = spearman(xa[ok], brk[ok]) - spearman(xb[ok], brk[ok])
    idx = _rng(f"break-rho-diff|{scope}|{a}|{b}").integers(0, ok.sum(),
                                                           (BOOTSTRAP, int(ok.sum())))
    dd = resampled_spearman(xa[ok], brk[ok], idx) - resampled_spearman(xb[ok], brk[ok], idx)
    dd = dd[np.isfinite(dd)]
    lo, hi = (np.quantile(dd, [0.025, 0.975]) if len(dd) >= BOOTSTRAP // 2
              else (math.nan, math.nan))
    out.update(best=a, best_rho=cand[0]["spearman"], best_ci=cand[0]["ci"], runner_up=b,
               runner_up_rho=cand[1]["spearman"], runner_up_ci=cand[1]["ci"],
               difference=_num(diff), difference_ci=[_num(lo), _num(hi)],
               paired_grasps=int(ok.sum()),
               decided=bool(math.isfinite(lo) and (lo > 0 or hi < 0)))
    return out


def _num(x) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _clean(o):
    """JSON-ready: NaN / inf -> None, numpy scalars -> Python, tuples -> lists."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple, np.ndarray)):
        return [_clean(v) for v in o]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return _num(o)
    return o


def _records(df) -> list[dict]:
    return [_clean(r) for r in df.to_dict("records")] if df is not None and len(df) else []


def _hold_summary(d, pop: str, tag: str) -> dict:
    """Hold rate (pooled trials, cluster-bootstrap CI by grasp) and held-in-all."""
    tcol = TRIALS_COLUMN[pop]
    k, n = d["trials_held"].to_numpy(float), d[tcol].to_numpy(float)
    lo, hi = cluster_bootstrap_ci(k, n, _rng(tag)) if len(d) else (math.nan, math.nan)
    y = d["held_all"].to_numpy(float)
    h_ci = cluster_bootstrap_ci(y, np.ones(len(y)), _rng(tag + "|held_all")) if len(y) \
        else (math.nan, math.nan)
    return {"grasps": int(len(d)), "trials": int(n.sum()), "trials_held": int(k.sum()),
            "hold_rate": _num(k.sum() / n.sum()) if n.sum() else None,
            "hold_rate_ci": [_num(lo), _num(hi)], "held_all": int(d["held_all"].sum()),
            "held_all_ratio": _num(float(d["held_all"].mean())) if len(d) else None,
            "held_all_ratio_ci": [_num(h_ci[0]), _num(h_ci[1])]}


def _confusion(d) -> dict:
    fc, y = d["force_closure"].to_numpy(bool), d["held_all"].to_numpy(bool)
    return {"fc_held": int((fc & y).sum()), "fc_not_held": int((fc & ~y).sum()),
            "not_fc_held": int((~fc & y).sum()), "not_fc_not_held": int((~fc & ~y).sum())}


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
    cols = list(predictors) if predictors is not None else _predictors_present(g)
    rows = []
    for pop in POPULATIONS:
        for scope, d in _scopes(population(g, pop)):
            y_all = d["held_all"].to_numpy(bool)
            rate_all = d[RATE_COLUMN[pop]].to_numpy(float)
            # one resample matrix per (population, scope), shared by its predictors
            w_all = resample_counts(len(d), _rng(f"auc|{pop}|{scope}")) if len(d) else None
            for col in cols:
                s = _as_float(d[col]).to_numpy() if col in d else np.full(len(d), np.nan)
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
                             "n_missing": int((~ok).sum()), "auc": _num(a),
                             "ci": [_num(lo), _num(hi)],
                             "spearman": _num(spearman(s, rate)),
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
    a, b = _as_float(d[cand[0]["predictor"]]).to_numpy(), \
        _as_float(d[second["predictor"]]).to_numpy()
    ok = np.isfinite(a) & np.isfinite(b)
    diff, lo, hi = paired_auc_difference(
        a[ok], b[ok], d["held_all"].to_numpy(bool)[ok],
        _rng(f"auc-diff|{pop}|{scope}|{cand[0]['predictor']}|{second['predictor']}"))
    out.update({"runner_up": second["predictor"], "runner_up_auc": second["auc"],
                "runner_up_ci": second["ci"], "difference": _num(diff),
                "difference_ci": [_num(lo), _num(hi)], "paired_grasps": int(ok.sum()),
                "decided": bool(math.isfinite(lo) and (lo > 0 or hi < 0))})
    return out


def eps_column(g) -> str | None:
    """The ε the strategy comparison uses: ε_L1 (8-edge), else the first ε present."""
    for c in ("eps_l1", "eps_l1_exact", "eps_linf", "eps_robust"):
        if c in g and len(g) and np.isfinite(_as_float(g[c])).any():
            return c
    return None


def normalised_eps(g, col: str) -> np.ndarray:
    """ε / the median ε of the object's force-closure grasps (all strategies), so objects
    of different sizes and ε scales can be pooled; NaN where the object has no FC grasp."""
    e = _as_float(g[col]).to_numpy()
    out = np.full(len(g), np.nan)
    obj = g["object"].astype(str).to_numpy() if "object" in g else np.full(len(g), "")
    fc = g["force_closure"].to_numpy(bool)
    for o in dict.fromkeys(obj):
        m = obj == o
        ref = e[m & fc & np.isfinite(e)]
        med = float(np.median(ref)) if len(ref) else math.nan
        if math.isfinite(med) and med > 0:
            out[m] = e[m] / med
    return out


def strategy_rows(g, tm, max_grasps: int | None = None) -> list[dict]:
    """Per strategy: planning yield and speed, contact spread, ε and hold (both
    populations).

    ``found``: grasps the planner returned (timings.csv); ``fc_ratio``: fraction of the
    scored grasps (a uniform random subset of those found, planner.keep_grasps) that are
    force closure; ``fc_per_s`` = found x fc_ratio / planning wall time (timings.csv
    ``plan_s``, summed over tasks). The rate uses timings.csv ``found_total`` (distinct
    grasps the budget found, before ``max_grasps`` kept a uniform subset) where the sweep
    recorded it: then it is exact. Older folders have only ``found``, capped at
    ``max_grasps``: where a task hit the cap (``tasks_capped``) the rate is a lower bound
    (``rate_kind``), and ``fc_per_s_uncapped`` is the exact rate over the tasks below it.
    ``fc_per_s_ci``: 95 % bootstrap CI, tasks resampled.
    ``distinct_contacts``: distinct surface samples (task, sample index s0..s3; or task,
    contact point where the index is missing) used by the scored grasps. ``eps_norm_*``:
    ε / the object's median FC ε (:func:`normalised_eps`), pooled over objects.
    """
    rows = []
    strategies = list(dict.fromkeys((list(tm["strategy"]) if len(tm) else [])
                                    + (list(g["strategy"]) if len(g) else [])))
    ecol = eps_column(g)
    enorm = normalised_eps(g, ecol) if ecol else np.full(len(g), np.nan)
    for s in strategies:
        sel = (g["strategy"] == s).to_numpy() if len(g) else np.zeros(0, bool)
        gs = g[sel]
        ts = tm[tm["strategy"] == s] if len(tm) else tm
        plan = _as_float(ts["plan_s"]).to_numpy() if "plan_s" in ts else np.zeros(0)
        plan_s = float(np.nansum(plan))
        found_t = _as_float(ts["found"]).to_numpy() if "found" in ts and len(ts) \
            else np.zeros(0)
        found = int(np.nansum(found_t)) if len(found_t) else int(len(gs))
        fc_ratio = float(gs["force_closure"].mean()) if len(gs) else math.nan
        fc_found = found * fc_ratio
        eps = _as_float(gs[ecol]).to_numpy() if ecol else np.zeros(0)
        eps = eps[np.isfinite(eps)]
        en = enorm[sel]
        en = en[np.isfinite(en)]
        capped = (found_t >= max_grasps) if max_grasps and len(found_t) else \
            np.zeros(len(found_t), bool)
        total_t = _as_float(ts["found_total"]).to_numpy() if "found_total" in ts \
            and len(ts) else np.zeros(0)
        exact = bool(len(total_t)) and bool(np.isfinite(total_t).all())
        if exact:
            # distinct grasps the budget found before max_grasps kept a subset (timings.csv
            # found_total, newer sweeps): the rate is exact, not bounded by the cap
            found_t, capped = total_t, np.zeros(len(total_t), bool)
            fc_found = float(total_t.sum()) * fc_ratio
        rate_ci = [None, None]
        uncapped = None
        if len(plan) and math.isfinite(fc_ratio):
            ok = np.isfinite(plan) & np.isfinite(found_t)
            pf, ff = plan[ok], found_t[ok] * fc_ratio
            if len(pf) >= 2 and pf.sum() > 0:
                w = resample_counts(len(pf), _rng(f"fc-rate|{s}"))
                with np.errstate(invalid="ignore", divide="ignore"):
                    r = (w @ ff) / (w @ pf)
                r = r[np.isfinite(r)]
                if len(r):
                    rate_ci = [_num(q) for q in np.quantile(r, [0.025, 0.975])]
            keep = ~capped[ok]
            if keep.any() and pf[keep].sum() > 0:
                uncapped = _num(ff[keep].sum() / pf[keep].sum())
        row = {"strategy": s, "tasks": int(len(ts)), "found": found, "grasps": int(len(gs)),
               "plan_s": _num(plan_s),
               "candidates": int(np.nansum(_as_float(ts["candidates"])))
               if "candidates" in ts and len(ts) else None,
               "fc_ratio": _num(fc_ratio), "fc_found": _num(fc_found),
               "fc_per_s": _num(fc_found / plan_s) if plan_s > 0 else None,
               "fc_per_s_ci": rate_ci, "tasks_capped": int(capped.sum()),
               "rate_kind": "exact" if exact or (max_grasps and not capped.any()) else
               ("lower bound" if capped.any() else "unknown cap"),
               "fc_per_s_uncapped": uncapped,
               "distinct_contacts": distinct_contacts(gs), "eps_column": ecol,
               "eps_l1_median": _num(np.median(eps)) if len(eps) else None,
               "eps_l1_q25": _num(np.quantile(eps, 0.25)) if len(eps) else None,
               "eps_l1_q75": _num(np.quantile(eps, 0.75)) if len(eps) else None,
               "eps_norm_median": _num(np.median(en)) if len(en) else None,
               "eps_norm_ci": _median_ci(en, f"eps-norm|{s}")}
        e2e, st = population(gs, "end_to_end"), population(gs, "settled")
        row["grasps_shaken"], row["grasps_settled"] = int(len(e2e)), int(len(st))
        row["settled_ratio"] = _num(len(st) / len(e2e)) if len(e2e) else None
        for pop, d in (("end_to_end", e2e), ("settled", st)):
            h = _hold_summary(d, pop, f"hold|{pop}|{s}")
            sfx = "" if pop == "end_to_end" else "_settled"
            row[f"hold_rate{sfx}"] = h["hold_rate"]
            row[f"hold_rate{sfx}_ci"] = h["hold_rate_ci"]
            row[f"held_all_ratio{sfx}"] = h["held_all_ratio"]
            row[f"held_all_ratio{sfx}_ci"] = h["held_all_ratio_ci"]
        rows.append(row)
    return rows


def _median_ci(x: np.ndarray, tag: str) -> list:
    """95 % percentile bootstrap CI of the median of ``x`` ([None, None] below 2 values)."""
    if len(x) < 2:
        return [None, None]
    idx = _rng(tag).integers(0, len(x), size=(BOOTSTRAP, len(x)))
    m = np.median(x[idx], axis=1)
    return [_num(q) for q in np.quantile(m, [0.025, 0.975])]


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
    from harness.experiment.stats import average_ranks
    ranks = {}
    out = {}
    for c in cols:
        x = _as_float(d[c]).to_numpy()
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
    held-in-all frequency (Wilson 95 % CI) and n (:func:`~harness.experiment.stats.
    reliability_bins`)."""
    from harness.experiment.stats import reliability_bins
    out = {}
    for c in PROBABILITY_PREDICTORS:
        if c not in _predictors_present(g):
            continue
        out[c] = {}
        for pop in POPULATIONS:
            d = population(g, pop)
            out[c][pop] = reliability_bins(_as_float(d[c]).to_numpy(),
                                           d["held_all"].to_numpy(bool), n_bins)
    return out


def losses(g, tm, errors, settle_rows: list[dict]) -> dict:
    """Where grasps were lost before any disturbance: failed tasks, tasks whose planner
    found nothing, and never-disturbed grasp units per object and status (the
    geometry check's ``geometry_mismatch`` among them)."""
    failed, empty = [], []
    err = {}
    if errors is not None and len(errors) and "task_id" in errors:
        err = dict(zip(errors["task_id"].astype(str),
                       errors.get("error", [""] * len(errors)).astype(str), strict=True))
    if len(tm) and "task_id" in tm:
        for _, r in tm.iterrows():
            tid = str(r["task_id"])
            if str(r.get("status")) != "ok":
                failed.append({"task_id": tid, "status": str(r.get("status")),
                               "error": err.get(tid, "")})
                continue
            n = _num(r.get("grasps"))
            if n is None and len(g) and "task_id" in g:
                n = float((g["task_id"].astype(str) == tid).sum())
            if n == 0:
                empty.append({"task_id": tid, "found": _num(r.get("found")),
                              "candidates": _num(r.get("candidates"))})
    per_obj: dict[str, dict[str, int]] = {}
    skip = {"object", "strategy", "controller", "finger", "profile", "grasps", "settled",
            "not_disturbed", "settled_ratio"}
    for r in settle_rows:
        o = per_obj.setdefault(str(r.get("object")), {})
        for k, v in r.items():
            if k not in skip and isinstance(v, (int, float)) and v:
                o[k] = o.get(k, 0) + int(v)
    geometry = {o: v.get("geometry_mismatch", 0) for o, v in per_obj.items()}
    # Which of the never-disturbed grasps were force closure (per strategy): the random
    # control's non-FC grasps cannot settle, and folding them in hides the planners' losses.
    fc_lost: dict[str, int] = {}
    non_fc_lost = 0
    if len(g) and {"settled", "force_closure", "strategy"} <= set(g.columns):
        lost = ~_as_bool(g["settled"]).to_numpy(bool)
        fc = _as_bool(g["force_closure"]).to_numpy(bool)
        non_fc_lost = int((lost & ~fc).sum())
        for strat, n in g.loc[lost & fc, "strategy"].astype(str).value_counts(
                sort=False).items():
            fc_lost[strat] = int(n)
    return {"failed_tasks": failed, "empty_tasks": empty,
            "not_disturbed_by_object": {o: v for o, v in per_obj.items() if v},
            "geometry_mismatch_by_object": geometry,
            "not_disturbed_fc_by_strategy": fc_lost, "not_disturbed_non_fc": non_fc_lost}


def _best_two(items: list[tuple[str, float | None, list]]):
    """The two largest of (name, value, ci) with a value, largest first."""
    have = sorted((t for t in items if t[1] is not None), key=lambda t: -t[1])
    return have[:2]


def _unpaired_diff_ci(a: np.ndarray, b: np.ndarray, stat, tag: str) -> list:
    """95 % bootstrap CI of stat(a) − stat(b), a and b resampled independently (different
    grasps or tasks), each as a (B, n) multiplicity matrix."""
    if len(a) < 2 or len(b) < 2:
        return [None, None]
    rng = _rng(tag)
    wa, wb = resample_counts(len(a), rng), resample_counts(len(b), rng)
    d = stat(wa, a) - stat(wb, b)
    d = d[np.isfinite(d)]
    return [_num(q) for q in np.quantile(d, [0.025, 0.975])] if len(d) else [None, None]


def _verdict(ci) -> str:
    lo, hi = ci
    if lo is None or hi is None:
        return "undecided"
    return "ahead" if lo > 0 or hi < 0 else "not distinguishable"


def findings(g, nums: dict) -> dict:
    """The report's answers, each with its evidence: the best predictor (and whether the
    paired CI of its AUC difference to the next one excludes 0), the best strategy for
    held-in-all, for normalised ε and for FC grasps per second of planning (with the
    runner-up and the bootstrap CI of the difference), and where grasps were lost."""
    out: dict = {"metric": {k: nums["best_predictor"][k] for k in
                            ("end_to_end|fc_only", "settled|fc_only")}}
    rows = nums["strategies"]
    by = {r["strategy"]: r for r in rows}

    def held(w, x):
        return (w @ x) / w.sum(1)

    def median_w(w, x):  # the median of each resample from its multiplicities
        order = np.argsort(x)
        c = np.cumsum(w[:, order], axis=1)
        k = (c >= (c[:, -1:] / 2)).argmax(1)
        return x[order][k]

    shaken = population(g, "end_to_end")
    hold = _best_two([(r["strategy"], r["held_all_ratio"], r["held_all_ratio_ci"])
                      for r in rows])
    out["hold"] = _strategy_answer(hold, lambda s: shaken[shaken["strategy"] == s][
        "held_all"].to_numpy(float), held, "hold-diff")
    ecol = eps_column(g)
    if ecol:
        en = normalised_eps(g, ecol)
        eps = _best_two([(r["strategy"], r["eps_norm_median"], r["eps_norm_ci"])
                         for r in rows])

        def ev(s):
            x = en[(g["strategy"] == s).to_numpy()]
            return x[np.isfinite(x)]
        out["eps"] = _strategy_answer(eps, ev, median_w, "eps-diff") | {"column": ecol}
    rate = _best_two([(r["strategy"], r["fc_per_s"], r["fc_per_s_ci"]) for r in rows])
    ans = {"best": rate[0][0], "value": rate[0][1], "ci": rate[0][2],
           "rate_kind": by[rate[0][0]]["rate_kind"]} if rate else {}
    if len(rate) == 2:
        second = by[rate[1][0]]
        ans |= {"runner_up": rate[1][0], "runner_up_value": rate[1][1],
                "runner_up_ci": rate[1][2], "runner_up_kind": second["rate_kind"]}
        lo_a, hi_b = rate[0][2][0], rate[1][2][1]
        # the runner-up's rate is a lower bound when it hit the cap: its true rate may be
        # higher, so the order is only decided when it is not
        ans["verdict"] = ("undecided: the runner-up's rate is a lower bound (max_grasps)"
                          if second["rate_kind"] != "exact" else
                          "undecided: no CI (a rate's CI resamples tasks; this needs two or "
                          "more per strategy)" if lo_a is None or hi_b is None else
                          "ahead" if lo_a > hi_b else "not distinguishable")
    out["rate"] = ans
    out["losses"] = nums["losses"]
    return out


def _strategy_answer(best2, values, stat, tag: str) -> dict:
    if not best2:
        return {}
    ans = {"best": best2[0][0], "value": best2[0][1], "ci": best2[0][2]}
    if len(best2) == 2:
        a, b = best2[0][0], best2[1][0]
        ci = _unpaired_diff_ci(values(a), values(b), stat, f"{tag}|{a}|{b}")
        ans |= {"runner_up": b, "runner_up_value": best2[1][1],
                "runner_up_ci": best2[1][2], "difference": _num(best2[0][1] - best2[1][1]),
                "difference_ci": ci, "verdict": _verdict(ci)}
    return ans


def distinct_contacts(gs) -> int:
    """Distinct contacts of the grasps: (task, sample index) pairs, or (task, point)."""
    if not len(gs):
        return 0
    task = gs["task_id"].astype(str).to_numpy() if "task_id" in gs else \
        np.full(len(gs), "")
    idx_cols = [f"s{i}" for i in range(4)]
    if all(c in gs for c in idx_cols) and np.isfinite(gs[idx_cols].to_numpy(float)).all():
        keys = {(t, int(v)) for c in idx_cols
                for t, v in zip(task, gs[c].to_numpy(float), strict=True)}
        return len(keys)
    keys = set()
    for i in range(4):
        p = np.round(gs[[f"p{i}_{a}" for a in "xyz"]].to_numpy(float), 9)  # 1 nm
        keys |= {(t, *map(float, q)) for t, q in zip(task, p, strict=True)}
    return len(keys)


def _fidelity_numbers(tr) -> dict:
    from harness.experiment.fidelity import CAPACITY_COLUMNS, better_capacity, fidelity_table
    caps = [c for c in CAPACITY_COLUMNS if c in tr]
    if not len(tr) or "break_magnitude" not in tr or not caps or \
            not (np.isfinite(_as_float(tr["break_magnitude"]))
                 & np.isfinite(tr[caps].apply(_as_float)).any(axis=1)).any():
        return {}  # no direction has both a break and a capacity (fixed magnitudes)
    table = fidelity_table(tr)
    out = {"table": _records(table)}
    if all(c in tr for c in ("capacity_l1", "capacity_linf")):
        out["better_capacity"] = _records(better_capacity(tr))
    return out


def decomposition_warnings(tm, markers: list[dict]) -> dict[str, list[str]]:
    """CoACD warnings per object, from timings.csv ``decomposition_warnings`` (a list
    written as text) and the task markers; each warning once per object."""
    out: dict[str, list[str]] = {}

    def add(obj, ws):
        for w in ws:
            if w and w not in out.setdefault(str(obj), []):
                out[str(obj)].append(str(w))

    if len(tm) and "decomposition_warnings" in tm:
        for obj, cell in zip(tm["object"], tm["decomposition_warnings"], strict=True):
            add(obj, _warning_list(cell))
    for m in markers:
        add(m.get("object"), m.get("decomposition_warnings") or [])
    return {k: v for k, v in out.items() if v}


def _warning_list(cell) -> list[str]:
    if isinstance(cell, (list, tuple)):
        return [str(c) for c in cell]
    if not isinstance(cell, str) or not cell.strip():
        return []
    if cell.strip().startswith("["):
        try:
            return [str(c) for c in ast.literal_eval(cell)]
        except (ValueError, SyntaxError):
            pass
    return [cell]


def weakest_break(trials, g):
    """Per grasp: the smallest breaking magnitude over its directions, with its ε_L1."""
    key = ["task_id", "grasp_id"]
    if "break_magnitude" not in trials or not len(trials):
        return g.iloc[0:0].assign(break_magnitude=np.zeros(0))
    t = trials
    if "control" in t:
        t = t[~_as_bool(t["control"])]
    t = t.assign(break_magnitude=_as_float(t["break_magnitude"]))
    w = t.groupby(key, sort=False)["break_magnitude"].min().reset_index()
    return w.merge(g[key + ["eps_l1", "strategy"]], on=key).dropna(subset=["break_magnitude"])


def _f(x, fmt=".3f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else \
        format(x, fmt)


def _ci(ci, fmt=".3f") -> str:
    return f"[{_f(ci[0], fmt)}, {_f(ci[1], fmt)}]"
