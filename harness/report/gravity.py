"""The answers in g (harness.sim.gravity_multiple): holds >= 1 g in all six axes, per
strategy; only when grasps.csv has the ``g_hold_*`` columns (the feature ran)."""

from __future__ import annotations

import numpy as np

from harness.core.stats import wilson_interval
from harness.report.tables import as_float
from harness.report.values import num, num_text

AXES = ("px", "mx", "py", "my", "pz", "mz")
HOLD_COLUMNS = [f"g_hold_{a}" for a in AXES]


def g_numbers(g) -> dict:
    """Per strategy: settled grasps M (a grasp that never settled has NaN multiples: its
    outcome was decided before any load, so it is counted apart, never as "< 1 g"), N of
    them holding >= 1 g along every axis with its 95 % Wilson interval, the median
    weakest-axis multiple and the median analytic one; {} without the columns."""
    if not len(g) or not all(c in g for c in HOLD_COLUMNS + ["g_hold_min"]):
        return {}
    rows = []
    for strategy, part in g.groupby("strategy", sort=True):
        low = as_float(part["g_hold_min"])
        ok = low.notna()
        m, n = int(ok.sum()), int((low[ok] >= 1.0).sum())
        lo, hi = wilson_interval(n, m)
        cap = as_float(part["g_capacity_min"]) if "g_capacity_min" in part else low * np.nan
        rows.append({"strategy": str(strategy), "grasps": int(len(part)), "settled": m,
                     "not_settled": int(len(part) - m), "hold_1g_all": n,
                     "hold_1g_rate": num(n / m) if m else None, "ci": [num(lo), num(hi)],
                     "median_g_hold_min": num(low[ok].median()) if m else None,
                     "median_g_capacity_min": num(cap[ok].median()) if m else None})
    return {"rows": rows}


def g_section(nums: dict) -> list[str]:
    """The markdown section; [] when the feature did not run."""
    rows = (nums.get("g_multiple") or {}).get("rows") or []
    if not rows:
        return []
    out = ["## How many g do the grasps hold?", "",
           "Per grasp and axis (±x, ±y, ±z of the object), the largest multiple of the "
           "object's weight held for the whole window (bisection of quasi-statically rising "
           "loads, gravity off: docs/protocol.md, \"Answers in physical units\"). Settled "
           "grasps only: a grasp that never settled is counted apart. 95 % Wilson "
           "intervals; the analytic weakest axis is the L1 circular-cone capacity × 4 grip "
           "/ (m g).", "",
           "| strategy | holds >= 1 g in all six directions | rate [95 % CI] | not settled "
           "| median weakest-axis multiple (g) | median analytic (g) |",
           "|---|---|---|---|---|---|"]
    for r in rows:
        ci = r["ci"]
        ci_txt = f"[{num_text(ci[0])}, {num_text(ci[1])}]" if ci[0] is not None else ""
        out.append(f"| {r['strategy']} | {r['hold_1g_all']} of {r['settled']} grasps | "
                   f"{num_text(r['hold_1g_rate'])} {ci_txt} | {r['not_settled']} | "
                   f"{num_text(r['median_g_hold_min'], '.2f')} | "
                   f"{num_text(r['median_g_capacity_min'], '.2f')} |")
    return out + [""]
