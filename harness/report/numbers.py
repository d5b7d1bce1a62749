"""The report's numbers, from the sweep's tables: every figure report.md and report.json show.

The sections (harness.report.sections) compute theirs with these: the
statistics of :mod:`harness.core.stats` applied to grasps.csv / trials.csv /
timings.csv per population, scope, predictor and strategy
(:mod:`~harness.report.predictors`, :mod:`~harness.report.strategies`,
:mod:`~harness.report.breaking`, :mod:`~harness.report.findings`),
with the settle / fidelity tables of :mod:`~harness.report.fidelity`.
"""

from __future__ import annotations

import ast

import numpy as np

from harness.core.stats import spearman
from harness.report.anytime import anytime_numbers, first_grasp_numbers
from harness.report.breaking import (
    best_break_predictor,
    break_predictor_rows,
    ramp_only,
    weakest_break,
)
from harness.report.predictors import (
    best_predictor,
    constant_predictors,
    identical_predictors,
    predictor_rows,
    reliability,
)
from harness.report.strategies import strategy_rows
from harness.report.tables import (
    BINARY_PREDICTORS,
    POPULATIONS,
    PREDICTORS,
    as_bool,
    as_float,
    population,
    predictors_present,
)
from harness.report.values import json_records, num


def strategy_numbers(g, tables: dict) -> dict:
    """The strategy table, with the config's max_grasps (None when unset or not a count)
    and which: ``max_grasps_state`` "set", "unset" (no key: a sweep without a cap writes
    its None as a comment) or "not a count" (a value that is no positive integer; the
    report refuses a folder whose config.toml is missing or not TOML); the config's
    enough_grasps; per strategy the time to the first FC grasp, to K distinct ones and the
    coverage (``plan_figures``) and the anytime curve (``anytime``:
    harness.report.anytime)."""
    cfg = tables.get("config") or {}
    planner = cfg.get("planner") if isinstance(cfg.get("planner"), dict) else {}
    raw = planner.get("max_grasps")
    ok = isinstance(raw, int) and not isinstance(raw, bool) and raw > 0
    max_grasps = int(raw) if ok else None
    state = "set" if ok else ("unset" if raw is None else "not a count")
    enough = planner.get("enough_grasps")
    tm = tables["timings"]
    return {"max_grasps": max_grasps, "max_grasps_state": state,
            "enough_grasps": enough if isinstance(enough, int)
            and not isinstance(enough, bool) else None,
            "strategies": strategy_rows(g, tm, max_grasps),
            "plan_figures": first_grasp_numbers(tm),
            "anytime": anytime_numbers(g, tm, planner)}


def counts(tables: dict, g) -> dict:
    """How many tasks, grasps (shaken, settled) and trials the sweep has, its FC ratio and
    the predictor columns present; ``g`` is :func:`prepare_grasps` of grasps.csv."""
    tm, tr = tables["timings"], tables["trials"]
    e2e, st = population(g, "end_to_end"), population(g, "settled")
    ctrl = as_bool(tr["control"]) if "control" in tr else None
    return {
        "tasks": int(len(tm)),
        "tasks_failed": int((tm["status"] != "ok").sum()) if len(tm) else 0,
        "grasps": int(len(g)), "grasps_shaken": int(len(e2e)),
        "grasps_settled": int(len(st)),
        "grasps_never_disturbed": int(len(e2e) - len(st)),
        "settle_source": "grasps.csv settled" if "settled" in tables["grasps"] else
        "no settled column: every shaken grasp taken as settled",
        "trials": int(len(tr)),
        "control_trials": int(ctrl.sum()) if ctrl is not None else 0,
        "fc_ratio": num(float(g["force_closure"].mean())) if len(g) else None,
        "predictors_used": predictors_present(g)}


def predictor_numbers(g, raw_grasps, used: list[str], cfg: dict) -> dict:
    """The predictor table, the best predictor per population and scope, the predictors
    not computed (``raw_grasps``: grasps.csv as read), constant or identical, and the
    reliability of the probability-valued ones."""
    rows = predictor_rows(g)
    out: dict = {"predictor_rows": rows}
    out["predictors"] = {r["predictor"]: {k: r[k] for k in ("auc", "ci", "note", "n")}
                         | ({"spearman_hold_rate": r["spearman"]}
                            if r["predictor"] not in BINARY_PREDICTORS else {})
                         for r in rows
                         if r["population"] == "end_to_end" and r["scope"] == "pooled"}
    if not out["predictors"]:
        out["predictors"] = {c: {"auc": None, "ci": [None, None], "n": 0,
                                 "note": "no shaken grasps"} for c in ("eps_l1",)}
    out["best_predictor"] = {f"{p}|{s}": best_predictor(g, rows, p, s)
                             for p in POPULATIONS for s in ("fc_only", "pooled")}
    out["predictors_not_computed"] = [p for p in PREDICTORS if p not in used]
    out["predictors_all_nan"] = [p for p in out["predictors_not_computed"]
                                 if p in raw_grasps]
    out["metrics_config"] = list((cfg.get("metrics") or {}).get("metrics") or [])
    out["constant_predictors"] = constant_predictors(rows)
    out["identical_predictors"] = identical_predictors(population(g, "end_to_end"), used)
    out["reliability"] = reliability(g)
    return out


def settle_numbers(tr, g) -> dict:
    """The settle table, never-disturbed grasp units per status, and the hold per group
    (end to end, then conditional on settling); empty without trials."""
    from harness.report.fidelity import hold_stats, settle_table
    if not (len(tr) and "grasp_id" in tr):
        return {"settle_table": [], "never_disturbed_by_status": {}, "hold_by_group": []}
    settle = settle_table(tr, g)
    both = [hold_stats(g, tr, conditional=c) for c in (False, True)]
    return {"settle_table": json_records(settle),
            "never_disturbed_by_status": {
                c: int(settle[c].sum()) for c in settle.columns
                if c not in ("object", "strategy", "controller", "finger", "profile",
                             "grasps", "settled", "not_disturbed", "settled_ratio")
                and settle[c].sum() > 0},
            "hold_by_group": json_records(both[0]) + json_records(both[1])}


def break_numbers(g, tr) -> dict:
    """Whether every broken direction comes from ramps (``ramp_only``), and with breaking
    magnitudes (ramp / bisect) the weakest-break Spearman ρ of ε_L1 and of every
    predictor, and the best of them."""
    out = {"ramp_only": ramp_only(tr)}
    if not (len(g) and "break_magnitude" in tr
            and as_float(tr["break_magnitude"]).notna().any()):
        return out
    w = weakest_break(tr, g)
    rows = break_predictor_rows(g, tr)
    return out | {"bisect": {"grasps": int(len(w)),
                       "spearman_eps_l1_weakest_break": num(
                           spearman(w["eps_l1"], w["break_magnitude"]))},
            "break_predictors": rows,
            "best_break_predictor": {s: best_break_predictor(g, tr, rows, s)
                                     for s in ("fc_only", "pooled")}}


def fidelity_numbers(tr) -> dict:
    from harness.report.fidelity import (
        CAPACITY_COLUMNS,
        better_capacity,
        fidelity_table,
    )
    caps = [c for c in CAPACITY_COLUMNS if c in tr]
    if not len(tr) or "break_magnitude" not in tr or not caps or \
            not (np.isfinite(as_float(tr["break_magnitude"]))
                 & np.isfinite(tr[caps].apply(as_float)).any(axis=1)).any():
        return {}  # no direction has both a break and a capacity (fixed magnitudes)
    table = fidelity_table(tr)
    out = {"table": json_records(table)}
    if all(c in tr for c in ("capacity_l1", "capacity_linf")):
        out["better_capacity"] = json_records(better_capacity(tr))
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
