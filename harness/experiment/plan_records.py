"""A task's planner figures that count grasps as a planner author does: distinct FC grasps
(harness.planners.diversity's tolerance), when the first FC grasp and the K-th distinct one
were found, and how much of the surface the kept grasps cover.

``plan_records`` is called by the task runner (harness.experiment.pipeline.run_task) after
planning and keeping; its keys go into the task's marker and from there into timings.csv
(docs/formats.md gives every column). The iterations are deterministic under the
iteration budget; the seconds are the planner's clock (``found_s``) and vary run to run,
as every timings.csv time does.
"""

from __future__ import annotations

import math

import numpy as np

# K of "time to K distinct FC grasps" when the sweep keeps every grasp (keep_grasps = 0);
# otherwise K = keep_grasps, the number a task needs.
DEFAULT_K = 10
# The columns plan_records adds to timings.csv, in order (after found / found_index_sets).
RECORD_COLUMNS = ("distinct_fc", "first_fc_iteration", "first_fc_s", "distinct_k",
                  "k_distinct_iteration", "k_distinct_s", "coverage")


def returned_fc(obj, gs, plan_cfg) -> np.ndarray:
    """(G,) bool: which returned grasps are force closure. Every planner but the
    unfiltered ``random`` control returns FC grasps only (harness.planners); the control's
    are tested here with the planner's own test (mu_plan, cone_edges), as Random4SP tests
    its candidates."""
    from harness.planners.strategies import CONTROLS
    if plan_cfg.strategy not in CONTROLS or not len(gs):
        return np.ones(len(gs), bool)
    from harness.analytic.metrics import force_closure
    return np.asarray(force_closure(gs.points, gs.normals, np.asarray(obj.center_mass, float),
                                    float(obj.rho), float(plan_cfg.mu), plan_cfg.cone_edges),
                      bool)


def plan_records(obj, samples, gs, kept, plan_cfg, keep_grasps: int) -> dict:
    """The task's diversity figures (RECORD_COLUMNS) from its returned grasps ``gs`` (in
    the order found), the kept subset ``kept`` and the surface ``samples``:

    distinct_fc:          distinct FC grasps among the returned (canonical count).
    first_fc_iteration/_s: iteration and planning time of the first FC grasp found (the
                          planner's own record, exact also when max_grasps kept a
                          subset; the control: the first FC grasp among those returned).
    distinct_k:           K (keep_grasps, or DEFAULT_K when every grasp is kept).
    k_distinct_iteration/_s: iteration and time at which the K-th distinct FC grasp was
                          found, in the order found (NaN when fewer); over the returned
                          grasps, so where max_grasps kept a uniform subset of more
                          (found < found_index_sets) an upper bound.
    coverage:             fraction of the surface samples within COVERAGE_RADIUS_RHO x
                          rho of a kept grasp's contact.
    """
    from harness.planners.diversity import (
        COVERAGE_RADIUS_RHO,
        Tolerance,
        count_distinct,
        distinct_leaders,
        surface_coverage,
    )
    from harness.planners.strategies import CONTROLS
    tol = Tolerance.for_object(obj.rho)
    fc = returned_fc(obj, gs, plan_cfg)
    order = np.argsort(gs.grasp_ids, kind="stable")  # the order found
    fc_rows = order[fc[order]]
    pts, nrm = gs.points[fc_rows], gs.normals[fc_rows]
    k = int(keep_grasps) if keep_grasps else DEFAULT_K
    out: dict = {"distinct_fc": count_distinct(pts, nrm, tol), "distinct_k": k}
    st = gs.stats
    if plan_cfg.strategy not in CONTROLS and st.get("first_iteration") is not None:
        out["first_fc_iteration"] = int(st["first_iteration"])
        out["first_fc_s"] = float(st.get("first_s", math.nan))
    elif len(fc_rows):
        out["first_fc_iteration"] = int(gs.found_iteration[fc_rows[0]])
        out["first_fc_s"] = float(gs.found_s[fc_rows[0]])
    else:
        out["first_fc_iteration"], out["first_fc_s"] = None, math.nan
    lead = np.flatnonzero(distinct_leaders(pts, nrm, tol, order="given"))
    if len(lead) >= k:
        row = fc_rows[lead[k - 1]]
        out["k_distinct_iteration"] = int(gs.found_iteration[row])
        out["k_distinct_s"] = float(gs.found_s[row])
    else:
        out["k_distinct_iteration"], out["k_distinct_s"] = None, math.nan
    out["coverage"] = surface_coverage(samples.points, kept.points,
                                       COVERAGE_RADIUS_RHO * float(obj.rho))
    return out
