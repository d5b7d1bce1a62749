"""The same grasp and the distinct grasps of a set (harness.planners.diversity), and the
stop-when-enough budget (PlanConfig.enough_grasps) that counts them."""

from __future__ import annotations

import numpy as np
import pytest

from harness.core.grasps import GraspSet
from harness.planners import PlanConfig, plan_grasps
from harness.planners.diversity import (
    ANGLE_TOL_DEG,
    DistinctTracker,
    Tolerance,
    count_distinct,
    distinct_leaders,
    same_grasp,
    surface_coverage,
)

TOL = Tolerance(0.005, 15.0)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _separated_grasps(rng, n=40):
    """n grasps whose contacts are all at least 3 cm from each other's: no two the same."""
    pts = rng.uniform(-1, 1, size=(n, 4, 3)) * 0.02 + np.arange(n)[:, None, None] * 0.1
    return pts, _unit(rng.normal(size=(n, 4, 3)))


def _two_planners(gs: GraspSet, rng) -> GraspSet:
    """The same contact sets, returned by 'another planner': grasps and contacts in
    another order."""
    rows = rng.permutation(len(gs))
    perm = np.array([rng.permutation(4) for _ in rows])
    take = np.arange(len(rows))[:, None]
    return GraspSet(gs.indices[rows][take, perm], gs.points[rows][take, perm],
                    gs.normals[rows][take, perm])


def _rotate(n, deg):
    """n turned by ``deg`` about an axis perpendicular to it."""
    axis = _unit(np.cross(n, [0.3, 0.5, 0.8]))
    a = np.radians(deg)
    return n * np.cos(a) + np.cross(axis, n) * np.sin(a)


def test_tolerance_is_five_mm_or_five_percent_of_rho_and_fifteen_degrees():
    assert Tolerance.for_object(0.06).position_m == 0.005  # hand-sized: the tip radius
    assert Tolerance.for_object(0.3).position_m == pytest.approx(0.015)  # 0.05 rho
    assert Tolerance.for_object(0.06).angle_deg == ANGLE_TOL_DEG == 15.0


def test_same_contact_sets_in_another_order_count_the_same(rng):
    pts, nrm = _separated_grasps(rng)
    # two grasps that are the same as others: every contact within 2 mm / 5 deg
    pts[1], nrm[1] = pts[0][[2, 0, 3, 1]] + 0.001, _unit(nrm[0][[2, 0, 3, 1]] + 0.05)
    pts[5], nrm[5] = pts[4][::-1], nrm[4][::-1]
    a = GraspSet(np.full((len(pts), 4), -1), pts, nrm)
    b = _two_planners(a, rng)
    assert count_distinct(a.points, a.normals, TOL) == len(pts) - 2
    assert count_distinct(b.points, b.normals, TOL) == len(pts) - 2
    # grasp by grasp: every permutation of the contacts is the same grasp
    assert same_grasp(a.points[7], a.normals[7], a.points[7][[3, 1, 0, 2]],
                      a.normals[7][[3, 1, 0, 2]], TOL)


def test_a_contact_moved_within_the_tolerance_is_the_same_grasp_beyond_it_another(rng):
    pts, nrm = _separated_grasps(rng)
    base = count_distinct(pts, nrm, TOL)
    assert base == len(pts)
    for dist, dist_same in ((0.0049, True), (0.0051, False)):
        moved = pts.copy()
        moved[3, 2] += _unit([1.0, -2.0, 0.5]) * dist
        # a second planner returning the moved grasp instead of the original
        assert count_distinct(moved, nrm, TOL) == base
        assert bool(same_grasp(pts[3], nrm[3], moved[3], nrm[3], TOL)) is dist_same
        # both in one set: one grasp within the tolerance, two beyond it
        both_p, both_n = np.concatenate([pts, moved[3:4]]), np.concatenate([nrm, nrm[3:4]])
        assert count_distinct(both_p, both_n, TOL) == base + (0 if dist_same else 1)
    for deg, deg_same in ((14.0, True), (16.0, False)):
        turned = nrm.copy()
        turned[3, 1] = _rotate(nrm[3, 1], deg)
        both_p, both_n = np.concatenate([pts, pts[3:4]]), np.concatenate([nrm, turned[3:4]])
        assert count_distinct(both_p, both_n, TOL) == base + (0 if deg_same else 1)


def _brute_leaders(pts, nrm, tol):
    lead = []
    for i in range(len(pts)):
        if not any(same_grasp(pts[i], nrm[i], pts[j], nrm[j], tol) for j in lead):
            lead.append(i)
    return lead


@pytest.mark.parametrize("seed", range(6))
def test_the_hash_is_exact_against_pairwise_comparison(seed):
    """Crowded contacts (many within the tolerance of each other, repeats, chains): the
    spatial hash finds exactly the pairs the definition says, in either order."""
    rng = np.random.default_rng(seed)
    samples = rng.normal(size=(14, 3)) * 0.004
    normals = _unit(rng.normal(size=(14, 3)) * 0.3 + [0, 0, 1])
    ids = np.array([rng.choice(14, 4, replace=False) for _ in range(80)])
    pts, nrm = samples[ids], normals[ids]
    tol = Tolerance(0.005, 40.0)
    given = distinct_leaders(pts, nrm, tol, order="given")
    assert list(np.flatnonzero(given)) == _brute_leaders(pts, nrm, tol)
    # the canonical count does not depend on the order of grasps or contacts
    canon = count_distinct(pts, nrm, tol)
    for _ in range(3):
        rows, cols = rng.permutation(len(pts)), rng.permutation(4)
        assert count_distinct(pts[rows][:, cols], nrm[rows][:, cols], tol) == canon
    # ... and is the greedy rule in the canonical order (leaders pairwise different,
    # every grasp the same as a leader)
    lead = np.flatnonzero(distinct_leaders(pts, nrm, tol))
    assert not any(same_grasp(pts[i], nrm[i], pts[j], nrm[j], tol)
                   for i in lead for j in lead if i < j)
    assert all(any(same_grasp(pts[i], nrm[i], pts[j], nrm[j], tol) for j in lead)
               for i in range(len(pts)))
    # the tracker, batch by batch, is the given order
    tr = DistinctTracker(tol)
    got = np.concatenate([tr.offer(pts[s:s + 9], nrm[s:s + 9]) for s in range(0, 80, 9)])
    assert (got == given).all() and tr.count == given.sum()


def test_the_tracker_stops_on_the_grasp_that_makes_the_limit(rng):
    pts, nrm = _separated_grasps(rng, 20)
    tr = DistinctTracker(TOL)
    first = tr.offer(pts[:5], nrm[:5], limit=8)
    assert first.all() and tr.stop_at is None
    second = tr.offer(pts[5:], nrm[5:], limit=8)
    assert tr.count == 8 and tr.stop_at == 2 and second.sum() == 3 and not second[3:].any()


def test_coverage_is_the_fraction_of_samples_near_a_contact():
    s = np.array([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.1, 0, 0]], float)
    assert surface_coverage(s, np.array([[0.0, 0, 0]]), 0.01) == 0.5
    assert surface_coverage(s, np.zeros((0, 3)), 0.01) == 0.0


def _plan(obj, samples, seed=1, **kw):
    budget = {"max_iterations": 400 if kw.get("strategy") in ("random4sp", "random")
              else 4, "max_grasps": 20000, "time_limit_s": None}
    return plan_grasps(obj, samples, PlanConfig(**(budget | kw)), np.random.default_rng(seed))


@pytest.fixture(scope="module")
def box():
    from harness.geometry.loading import load_object
    obj = load_object("box")
    return obj, obj.surface_samples(300, "even", seed=0)


@pytest.mark.parametrize("strategy", ["near_cm", "medial_point", "random4sp", "random"])
def test_enough_grasps_stops_on_the_distinct_grasp_that_makes_it(box, strategy):
    obj, samples = box
    gs = _plan(obj, samples, strategy=strategy, enough_grasps=24)
    st = gs.stats
    assert st["stopped_by"] == "enough_grasps" and st["distinct"] == 24
    tol = Tolerance.for_object(obj.rho)
    assert distinct_leaders(gs.points, gs.normals, tol, order="given").sum() == 24
    # the last grasp is the 24th distinct one: nothing was kept after it
    assert distinct_leaders(gs.points, gs.normals, tol, order="given")[-1]
    # found_iteration: in the order found, within the iterations run
    it = gs.found_iteration
    assert (np.diff(it) >= 0).all() and it.min() >= 1 and it.max() == st["candidates"]
    if strategy in ("random4sp", "random"):
        assert st["candidates"] == it[-1]  # the run ended on that candidate
    again = _plan(obj, samples, strategy=strategy, enough_grasps=24)
    assert np.array_equal(again.indices, gs.indices)
    assert np.array_equal(again.found_iteration, gs.found_iteration)


def test_enough_grasps_does_not_depend_on_random4sps_batching(box):
    """Random4SP's full-test batch sizes follow the clock; the stop must not."""
    obj, samples = box
    a = _plan(obj, samples, strategy="random4sp", enough_grasps=20, test_batch=1)
    b = _plan(obj, samples, strategy="random4sp", enough_grasps=20, test_batch=64)
    assert np.array_equal(a.indices, b.indices)
    for k in ("candidates", "prefilter_passed", "fc_tested", "fc_passed"):
        assert a.stats[k] == b.stats[k], k


def test_concurrent_enough_spreads_over_the_points_and_costs_draws(box):
    obj, samples = box
    full = _plan(obj, samples, strategy="near_cm")
    enough = _plan(obj, samples, strategy="near_cm", enough_grasps=24)
    # every point of the budget contributed (its share of 24), not the first point alone
    assert set(enough.found_iteration) == {1, 2, 3, 4}
    assert len(enough) == 24 and full.stats["found_index_sets"] > 100 * len(enough)
    assert enough.stats["prefilter_passed"] < full.stats["prefilter_passed"] / 10
    # without enough_grasps: the first grasp is recorded too
    assert full.stats["first_iteration"] == 1 and full.stats["first_s"] >= 0
