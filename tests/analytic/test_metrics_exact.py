"""ScoreConfig, eps_linf against the full Minkowski hull, the circular-cone epsilon and the
robust metrics: closed bounds, invariances, limits and seeding."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from harness.analytic import exact, kkt_newton
from harness.analytic.hull import IncrementalHull, inradius, inradius_rebuild, qhull
from harness.analytic.metrics import ScoreConfig, force_closure, score_grasps
from harness.analytic.wrench import primitive_wrenches
from harness.core.errors import ConfigError
from harness.core.testing import assert_arrays_close, assert_finite
from harness.geometry.loading import load_object

EXACT = ScoreConfig(metrics=("exact",))
NO_NOISE = dict(sigma_contact_m=0.0, sigma_normal_deg=0.0, sigma_mu=0.0, sigma_com_m=0.0)


@pytest.fixture(scope="module")
def box():
    return load_object("box")


def random_grasps(obj, g, rng, n=600):
    s = obj.surface_samples(n)
    idx = np.array([rng.choice(len(s), 4, replace=False) for _ in range(g)])
    return s.points[idx], s.normals[idx]


def fc_grasps(obj, g, rng, m=8):
    p, n = random_grasps(obj, 6 * g, rng)
    fc = force_closure(p, n, obj.center_mass, obj.rho, 0.5, m)
    assert fc.sum() >= g
    return p[fc][:g], n[fc][:g]


def polygon_eps(p, n, obj, m, circumscribed=False):
    w = primitive_wrenches(p, n, obj.center_mass, obj.rho, 0.5, m, circumscribed)
    return np.array([max(0.0, -qhull(x).equations[:, -1].max()) for x in w])


# ---- config -------------------------------------------------------------------------------
def test_score_config_validates_and_names_the_field():
    for bad, field in ((dict(mu=-1.0), "mu"), (dict(cone_edges=2), "cone_edges"),
                       (dict(metrics=("l1", "l3")), "metrics"),
                       (dict(robust_samples=0), "robust_samples"),
                       (dict(sigma_mu=-0.1), "sigma_mu"), (dict(seed=-1), "seed")):
        with pytest.raises(ConfigError, match=f"^{field} ="):
            ScoreConfig(**bad)
    assert ScoreConfig(metrics=("robust", "LINF")).metrics == ("l1", "linf", "robust")


def test_config_form_only(box, rng):
    """mu and cone_edges come from the ScoreConfig (the 0.x positional mu and the mu= /
    cone_edges= / linf= overrides are gone: refused, not silently reinterpreted)."""
    p, n = random_grasps(box, 40, rng)
    cols = score_grasps(p, n, box.center_mass, box.rho,
                        ScoreConfig(mu=0.4, cone_edges=6)).to_columns()
    assert (cols["mu"] == 0.4).all() and (cols["cone_edges"] == 6).all()
    assert "eps_robust" not in cols and "eps_l1_exact" not in cols  # not asked for: absent
    with pytest.raises(TypeError, match="must be a ScoreConfig"):
        score_grasps(p, n, box.center_mass, box.rho, 0.4)
    with pytest.raises(TypeError):
        score_grasps(p, n, box.center_mass, box.rho, mu=0.4)


# ---- eps_linf: equal to the hull of every Minkowski sum -----------------------------------
def minkowski_hull_eps(p, n, obj, m):
    w = primitive_wrenches(p[None], n[None], obj.center_mass, obj.rho, 0.5, m)[0]
    per = [np.vstack([np.zeros(6), c]) for c in w.reshape(4, m, 6)]
    sums = np.array([a + b + c + d for a, b, c, d in itertools.product(*per)])
    return -ConvexHull(sums).equations[:, -1].max()


def test_eps_linf_equals_full_minkowski_hull_on_50_grasps(box, rng):
    """(m+1)^4 sums; m = 4 keeps the reference hull at ~0.3 s per grasp."""
    p, n = fc_grasps(box, 50, rng, m=4)
    s = score_grasps(p, n, box.center_mass, box.rho, ScoreConfig(cone_edges=4))
    ref = np.array([minkowski_hull_eps(p[k], n[k], box, 4) for k in range(50)])
    assert_arrays_close(s.eps_linf, ref, rtol=1e-9)


def test_eps_linf_equals_full_9_pow_4_hull(box, rng):
    p, n = fc_grasps(box, 2, rng)
    s = score_grasps(p, n, box.center_mass, box.rho)
    ref = [minkowski_hull_eps(p[k], n[k], box, 8) for k in range(2)]
    assert_arrays_close(s.eps_linf, ref, rtol=1e-9)


def test_incremental_hull_equals_qhull_of_all_points(rng):
    """Beneath-beyond insertions give the hull qhull builds from scratch: same vertices and
    the same nearest-facet offset (random 6-D points)."""
    for _ in range(3):
        pts = rng.normal(size=(60, 6))
        h = IncrementalHull(qhull(pts[:32]))
        for q in pts[32:]:
            h.add(q)
        ref = qhull(pts)
        got = h.vertices()
        assert len(got) == len(ref.vertices)
        assert_arrays_close(np.sort(got, axis=0), np.sort(pts[ref.vertices], axis=0), atol=0)
        assert_arrays_close(h.certified(), -ref.equations[:, -1].max(), rtol=1e-12)


def test_inradius_of_a_point_set_equals_its_qhull_inradius(box, rng):
    """inradius with the support function of a finite set X (h(u) = max_x u.x) from a
    subset of X is the inradius of conv(X), on grasp wrenches plus two-contact sums: each
    contact's wrenches lie in one plane, the degenerate case where an insertion can fail
    and the hull restarts from qhull."""
    p, n = fc_grasps(box, 6, rng)
    w = primitive_wrenches(p, n, box.center_mass, box.rho, 0.5, 8)
    for x in w:
        per = x.reshape(4, 8, 6)
        X = np.vstack([x] + [(per[i][:, None] + per[j][None]).reshape(-1, 6)
                             for i, j in ((0, 1), (2, 3))])

        def support(u, X=X):
            v = u @ X.T
            j = np.argmax(v, axis=1)
            return v[np.arange(len(u)), j], X[j][:, None]

        ref = -qhull(X).equations[:, -1].max()
        assert_arrays_close(inradius(x, support, 1e-13), ref, rtol=1e-11)
        assert_arrays_close(inradius_rebuild(x, support, 1e-13), ref, rtol=1e-11)


# ---- circular cones -----------------------------------------------------------------------
@pytest.mark.slow  # the 64-gon reference hull: ~10 s (a 128-gon one took ~80 s)
def test_exact_between_inscribed_and_circumscribed_polygons(box, rng):
    p, n = fc_grasps(box, 1, rng)  # one grasp: the 64-gon hull (256 wrenches) is slow
    ex = score_grasps(p, n, box.center_mass, box.rho, EXACT).eps_l1_exact
    gaps = []
    for m in (8, 32, 64):
        lo, hi = polygon_eps(p, n, box, m), polygon_eps(p, n, box, m, True)
        assert (lo <= ex * (1 + 1e-7)).all() and (ex <= hi * (1 + 1e-7)).all(), m
        gaps.append(hi - lo)
    assert (gaps[1] < gaps[0]).all() and (gaps[2] < gaps[1]).all()
    # the bracket closes like sec(pi/m) - 1: 0.0146 x from 8 to 64 edges (0.0166 here)
    assert (gaps[2] < 0.02 * gaps[0]).all()


def test_grasp_fc_only_with_circular_cones_gets_positive_eps(box):
    rng = np.random.default_rng(7)
    p, n = random_grasps(box, 1500, rng)
    # keep every inscribed-FC-failing grasp the circumscribed polygon calls FC, plus a few
    # of each other kind (exact costs ~0.3 s per FC grasp)
    fc_in = force_closure(p, n, box.center_mass, box.rho, 0.5)
    fc_out = force_closure(p, n, box.center_mass, box.rho, 0.5 / np.cos(np.pi / 8))
    keep = np.r_[np.flatnonzero(~fc_in & fc_out), np.flatnonzero(fc_in)[:3],
                 np.flatnonzero(~fc_out)[:20]]
    p, n = p[keep], n[keep]
    s = score_grasps(p, n, box.center_mass, box.rho, EXACT)
    only = np.flatnonzero(s.fc_exact & ~s.force_closure)
    assert len(only) >= 1, "no circular-only FC grasp in the pool: the test cannot fail"
    assert (s.eps_l1_exact[only] > 0).all() and (s.eps_l1[only] == 0).all()
    hi = polygon_eps(p[only], n[only], box, 8, circumscribed=True)
    assert (s.eps_l1_exact[only] <= hi * (1 + 1e-7)).all()
    # never below the inscribed polygon, and 0 where the circumscribed one is not FC
    assert (s.eps_l1_exact >= s.eps_l1 * (1 - 1e-7)).all()
    out = ~force_closure(p, n, box.center_mass, box.rho, 0.5 / np.cos(np.pi / 8))
    assert (s.eps_l1_exact[out] == 0).all()


def test_facet_screen_rejects_only_grasps_not_fc_with_circular_cones(box):
    """exact.separated_by_facets (the shortcut for grasps not FC with the inscribed
    polygon) against the certified cutting planes on every such candidate of a pool: it
    rejects many, and never one the circular cones make force closure."""
    rng = np.random.default_rng(11)
    p, n = random_grasps(box, 1500, rng)
    fc_in = force_closure(p, n, box.center_mass, box.rho, 0.5)
    fc_out = force_closure(p, n, box.center_mass, box.rho, 0.5 / np.cos(np.pi / 8))
    cand = np.flatnonzero(~fc_in & fc_out)
    w = primitive_wrenches(p[cand], n[cand], box.center_mass, box.rho, 0.5, 8)
    rejected, fc_circ = [], []
    for k in range(len(cand)):
        hull = qhull(w[k])
        rejected.append(exact.separated_by_facets(p[cand[k]], n[cand[k]], box.center_mass,
                                                  box.rho, 0.5, hull))
        e = exact.eps_exact_certified(p[cand[k]], n[cand[k]], box.center_mass, box.rho, 0.5,
                                      w[k], "l1", hull)
        fc_circ.append(e > 1e-9)
    rejected, fc_circ = np.array(rejected), np.array(fc_circ)
    assert fc_circ.any() and rejected.any()  # both kinds present: the test can fail
    assert not (rejected & fc_circ).any()


def test_screen_rejected_grasp_fc_with_circular_cones_gets_its_exact_eps(box):
    """Grasps just above their circular-cone FC threshold mu* (found by bisection), where
    the inscribed 8-gon is not FC and the screen before qhull (Gilbert, then NNLS) already
    rejects them: eps_l1_exact must still be decided on the circular cones, equal to the
    certified cutting planes, not left at 0 because the grasp never reached qhull."""
    rng = np.random.default_rng(7)
    p, n = random_grasps(box, 1500, rng)
    com, rho = box.center_mass, box.rho

    def eps(k, mu):
        w = primitive_wrenches(p[k][None], n[k][None], com, rho, mu, 8)[0]
        return exact.eps_l1_exact_batch(p[k][None], n[k][None], com, rho, mu, [w],
                                        [qhull(w)])[0], w

    checked = 0
    for k in (173, 398, 527):  # circular-only candidates of this pool at mu = 0.5
        lo, hi = 0.3, 0.6
        assert eps(k, hi)[0] > 1e-9 and eps(k, lo)[0] <= 1e-9
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if eps(k, mid)[0] > 1e-9 else (mid, hi)
        mu = 1.02 * hi
        s = score_grasps(p[k][None], n[k][None], com, rho, ScoreConfig(metrics=("exact",), mu=mu))
        w = eps(k, mu)[1]
        cert = exact.eps_exact_certified(p[k], n[k], com, rho, mu, w, "l1", qhull(w))
        assert cert > 1e-9 and not s.force_closure[0]
        assert s.fc_exact[0] and s.eps_l1_exact[0] == pytest.approx(cert, rel=1e-6)
        checked += s.reason[0] == "not_force_closure"
    assert checked >= 2, "no screen-rejected grasp among them: the test cannot fail"


@pytest.fixture(scope="module")
def circular_candidates():
    """Grasps not FC with the inscribed 8-gon, not separated from the origin by the
    circumscribed one nor by the facet screen (those the exact metric must decide), from
    random grasps on five objects: (obj, points (4, 3), normals, inscribed wrenches, hull)."""
    rng = np.random.default_rng(7)
    out = []
    for name in ("box", "cone", "torus", "ellipsoid", "cup"):
        obj = load_object(name)
        p, n = random_grasps(obj, 700, rng)
        fc_in = force_closure(p, n, obj.center_mass, obj.rho, 0.5)
        fc_out = force_closure(p, n, obj.center_mass, obj.rho, 0.5 / np.cos(np.pi / 8))
        cand = np.flatnonzero(~fc_in & fc_out)
        w = primitive_wrenches(p[cand], n[cand], obj.center_mass, obj.rho, 0.5, 8)
        for k, c in enumerate(cand):
            hull = qhull(w[k])
            if not exact.separated_by_facets(p[c], n[c], obj.center_mass, obj.rho, 0.5, hull):
                out.append((obj, p[c], n[c], w[k], hull))
    return out


def test_exact_decides_circular_only_candidates_as_the_cutting_planes_do(circular_candidates):
    """On every candidate: the same FC verdict as the certified cutting planes and the same
    eps to 1e-6, and Newton itself answers the FC ones (after the push-out makes the inner
    hull hold the origin), so none waits for the cutting planes."""
    got, cert, newton = [], [], []
    for obj, p, n, w, hull in circular_candidates:
        got.append(exact.eps_l1_exact_batch(p[None], n[None], obj.center_mass, obj.rho, 0.5,
                                            [w], [hull])[0])
        cert.append(exact.eps_exact_certified(p, n, obj.center_mass, obj.rho, 0.5, w, "l1",
                                              hull))
        newton.append(exact.eps_l1_newton(p - obj.center_mass, -n, 0.5, obj.rho, w, hull))
    got, cert = np.array(got), np.array(cert)
    fc = cert > 1e-9
    assert fc.sum() >= 3 and (~fc).sum() >= 3, "both kinds present: the test can fail"
    assert ((got > 1e-9) == fc).all()
    assert_arrays_close(got[fc], cert[fc], rtol=1e-6)
    assert (got[~fc] <= 1e-9).all()
    answered = np.array([x is not None for x in newton])
    assert answered[fc].mean() >= 0.9
    # a Newton answer is h at a unit direction: never below eps (the certified value is a
    # lower bound within EXACT_TOL of it)
    assert (np.array([x for x in newton if x is not None])
            >= cert[answered] * (1 - 1e-12) - 1e-15).all()


def test_exact_does_not_depend_on_the_batch(circular_candidates, rng):
    """eps_l1_exact_batch (all starts in lock step) gives each grasp the same float alone,
    in a batch and shuffled, FC grasps and circular-only candidates mixed; and
    score_grasps over 300 grasps at once equals it in lots of 37."""
    box = load_object("box")
    p, n = fc_grasps(box, 30, rng)
    w = list(primitive_wrenches(p, n, box.center_mass, box.rho, 0.5, 8))
    hulls = [qhull(x) for x in w]
    cand = [x for x in circular_candidates if x[0].name == "box"]
    assert len(cand) >= 3
    p = np.concatenate([p, np.array([x[1] for x in cand])])
    n = np.concatenate([n, np.array([x[2] for x in cand])])
    w += [x[3] for x in cand]
    hulls += [x[4] for x in cand]
    whole = exact.eps_l1_exact_batch(p, n, box.center_mass, box.rho, 0.5, w, hulls)
    assert_finite(whole)
    perm = rng.permutation(len(p))
    shuffled = np.empty_like(whole)
    shuffled[perm] = exact.eps_l1_exact_batch(p[perm], n[perm], box.center_mass, box.rho, 0.5,
                                              [w[i] for i in perm], [hulls[i] for i in perm])
    alone = [exact.eps_exact_one(p[i], n[i], box.center_mass, box.rho, 0.5, w[i], hull=hulls[i])
             for i in range(0, len(p), 4)]
    assert np.array_equal(whole, shuffled)
    assert np.array_equal(whole[::4], alone)
    q, m = random_grasps(box, 300, rng)
    at_once = score_grasps(q, m, box.center_mass, box.rho, EXACT).eps_l1_exact
    lots = np.concatenate([score_grasps(q[i:i + 37], m[i:i + 37], box.center_mass, box.rho,
                                        EXACT).eps_l1_exact for i in range(0, 300, 37)])
    assert (at_once > 0).sum() >= 50
    assert np.array_equal(at_once, lots)


def test_push_out_proves_inside_or_outside_of_a_ball():
    """hull.push_out on a ball of radius 1 about c (support h(u) = c.u + 1) from a small
    simplex on its boundary side: c = 0 holds the origin (the grown hull's vertices hold it
    too), |c| = 2 does not (a direction with h <= 0 proves it)."""
    from harness.analytic.hull import push_out

    rng = np.random.default_rng(5)
    for c, want in ((np.zeros(6), "inside"), (np.r_[2.0, np.zeros(5)], "outside")):
        def support(u, c=c):
            return u @ c + 1.0, (c + u)[:, None]

        d = np.r_[1.0, np.zeros(5)] + 0.1 * rng.normal(size=(7, 6))
        start = c + 0.9 * d / np.linalg.norm(d, axis=1, keepdims=True)
        state, pts = push_out(start, support)
        assert state == want
        if want == "inside":
            assert (-qhull(pts).equations[:, -1]).min() > 0
            assert (np.linalg.norm(pts - c, axis=1) <= 1 + 1e-9).all()  # points of the ball
        else:
            assert pts is None


def test_exact_invariant_under_rigid_motion_and_scaling(box, rng):
    p, n = fc_grasps(box, 4, rng)
    c = box.center_mass
    ref = score_grasps(p, n, c, box.rho, EXACT).eps_l1_exact
    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    t = rng.normal(size=3)
    moved = score_grasps(p @ R.T + t, n @ R.T, R @ c + t, box.rho, EXACT).eps_l1_exact
    scaled = score_grasps(p * 3.0, n, c * 3.0, box.rho * 3.0, EXACT).eps_l1_exact
    assert_arrays_close(moved, ref, rtol=1e-6)
    assert_arrays_close(scaled, ref, rtol=1e-6)


def test_exact_linf_between_l1_exact_and_linear_linf(box, rng):
    p, n = fc_grasps(box, 3, rng)
    s = score_grasps(p, n, box.center_mass, box.rho,
                     ScoreConfig(metrics=("linf", "exact", "linf_exact")))
    assert_finite(s.eps_linf_exact)
    assert (s.eps_linf_exact >= s.eps_linf * (1 - 1e-7)).all()  # inscribed inside circular
    assert (s.eps_linf_exact >= s.eps_l1_exact * (1 - 1e-7)).all()


def newton_vs_certified(p, n, obj, mu=0.5):
    """(Newton values, None where it does not answer; certified cutting-plane values) of FC
    grasps p, n (G, 4, 3) on obj."""
    w = primitive_wrenches(p, n, obj.center_mass, obj.rho, mu, 8)
    fast, cert = [], []
    for k in range(len(p)):
        hull = qhull(w[k])
        fast.append(exact.eps_l1_newton(p[k] - obj.center_mass, -n[k], mu, obj.rho, w[k], hull))
        cert.append(exact.eps_exact_certified(p[k], n[k], obj.center_mass, obj.rho, mu, w[k],
                                              "l1", hull))
    return fast, np.array(cert)


def assert_newton_exact(fast, cert, min_answered):
    """Every Newton answer is h at a unit direction, so >= eps >= the certified lower bound
    (within EXACT_TOL of eps): equal to 1e-6 relative means it found the minimum."""
    got = np.array([np.nan if f is None else f for f in fast])
    yes = np.isfinite(got)
    assert yes.mean() >= min_answered, f"Newton answered only {yes.sum()} of {len(got)}"
    assert (got[yes] >= cert[yes] * (1 - 1e-12)).all()
    assert_arrays_close(got[yes], cert[yes], rtol=1e-6)


def test_newton_equals_certified_exact_on_random_grasps(rng):
    """Random FC grasps over four objects (planar, curved, ring, apex): the fast path's value
    is the certified one (measured: 362 of 362 benchmark FC grasps to 7e-8, 1 unanswered)."""
    fast, cert = [], []
    for name in ("box", "cylinder", "torus", "cone"):
        obj = load_object(name)
        p, n = random_grasps(obj, 300, rng)
        fc = np.flatnonzero(force_closure(p, n, obj.center_mass, obj.rho, 0.5, 8))[:12]
        assert len(fc) == 12, name
        f, c = newton_vs_certified(p[fc], n[fc], obj)
        fast += f
        cert.append(c)
    assert_newton_exact(fast, np.concatenate(cert), 0.9)


@pytest.fixture(scope="module")
def planner_grasps():
    """FC grasps of three planners on three objects (a few of each: ~2 s of planning)."""
    from harness.planners import PlanConfig, plan_grasps
    out = []
    for name, strategy in (("box", "near_cm"), ("torus", "medial_point"),
                           ("l_shape", "uniform"), ("cup", "random4sp")):
        obj = load_object(name)
        cfg = PlanConfig(strategy=strategy, mu=0.5, time_limit_s=2.0, max_iterations=30,
                         max_members=4)
        gs = plan_grasps(obj, obj.surface_samples(400, "facets"), cfg,
                         np.random.default_rng(3))
        fc = force_closure(gs.points, gs.normals, obj.center_mass, obj.rho, 0.5, 8)
        k = np.flatnonzero(fc)[:8]
        out.append((obj, gs.points[k], gs.normals[k]))
    return out


def test_newton_equals_certified_exact_on_planner_grasps(planner_grasps):
    """Concurrent and Random4SP grasps (structured: near-symmetric, shared contacts)."""
    fast, cert = [], []
    for obj, p, n in planner_grasps:
        f, c = newton_vs_certified(p, n, obj)
        fast += f
        cert.append(c)
    assert len(fast) >= 20
    assert_newton_exact(fast, np.concatenate(cert), 0.9)


def box_grasp(points, faces):
    """Contacts on the box's faces: points (4, 3) and the face axis of each ("x", "y", "z")."""
    p = np.array(points, float)
    n = np.zeros((4, 3))
    for i, f in enumerate(faces):
        j = "xyz".index(f)
        n[i, j] = np.sign(p[i, j])
    return p, n


def test_exact_on_near_degenerate_grasps(box, rng):
    """Coplanar contacts off-centre, two antipodal pairs, and the FC grasps of smallest eps
    in a random pool: eps_exact_one equals the certified value, and where Newton answers
    it is exact."""
    a, b, c = 0.05, 0.03, 0.02  # the box's half extents (m), centred on its mass centre
    assert_arrays_close(box.center_mass, [0, 0, 0], atol=1e-12)
    made = [box_grasp([(a, 0.01, 0.005), (-a, -0.02, 0.005), (0.015, b, 0.005),
                       (-0.01, -b, 0.005)], "xxyy"),
            box_grasp([(a, 0.01, 0.0), (-a, 0.01, 0.0), (0.0, 0.0, c), (0.0, 0.0, -c)], "xxzz")]
    p, n = random_grasps(box, 2000, rng)
    eps = score_grasps(p, n, box.center_mass, box.rho, ScoreConfig(metrics=("l1",))).eps_l1
    low = np.flatnonzero(eps > 0)[np.argsort(eps[eps > 0])[:4]]
    p = np.concatenate([np.array([x[0] for x in made]), p[low]])
    n = np.concatenate([np.array([x[1] for x in made]), n[low]])
    assert force_closure(p, n, box.center_mass, box.rho, 0.5, 8).all()
    assert eps[low].max() < 0.01  # the pool's marginal end
    fast, cert = newton_vs_certified(p, n, box)
    w = primitive_wrenches(p, n, box.center_mass, box.rho, 0.5, 8)
    one = [exact.eps_exact_one(p[k], n[k], box.center_mass, box.rho, 0.5, w[k])
           for k in range(len(p))]
    assert_arrays_close(one, cert, rtol=1e-6)
    assert_newton_exact(fast, cert, 0.5)


def test_exact_where_whole_friction_disks_touch(box, rng):
    """Contacts at four face centres in one plane (r_i parallel to n_i): the nearest face
    holds whole disks, the kink of h_i (FLAT). Newton answers; its value lies in the
    32-gon bracket and no direction within 1e-3 rad of its own is lower (a local minimum,
    to rounding). (The cutting planes need ~150 s here and stop at a gap of 3.5e-6:
    measured.)"""
    a, b = 0.05, 0.03
    p, n = box_grasp([(a, 0, 0), (-a, 0, 0), (0, b, 0), (0, -b, 0)], "xxyy")
    w = primitive_wrenches(p[None], n[None], box.center_mass, box.rho, 0.5, 8)[0]
    D = kkt_newton.Disks.of(p - box.center_mass, -n, 0.5, box.rho)
    hull = qhull(w)
    e = exact.eps_l1_newton(p - box.center_mass, -n, 0.5, box.rho, w, hull)
    assert e is not None
    lo = polygon_eps(p[None], n[None], box, 32)[0]
    hi = polygon_eps(p[None], n[None], box, 32, circumscribed=True)[0]
    assert lo <= e <= hi
    # the direction it ends at: Newton's from the facets again
    u = hull.equations[:, :6]
    vals = D.h(u).max(axis=1)
    assert vals.min() >= e * (1 - 1e-12)  # no facet normal below it
    best = None
    for x in u[np.argsort(vals)[:20]]:
        got, uu, _, _, _ = kkt_newton.newton_l1(D, x[None], np.ones((1, 4), int),
                                        np.full((1, 4), 0.25), np.zeros((1, 4, 2)))
        if np.isfinite(got[0]) and abs(got[0] - e) <= 1e-12 * e:
            best = uu[0]
            break
    assert best is not None
    d = rng.normal(size=(4000, 6))
    d -= (d @ best)[:, None] * best
    d *= (1e-3 * rng.uniform(size=4000) / np.linalg.norm(d, axis=1))[:, None]
    v = best + d
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    assert D.h(v).max(axis=1).min() >= e * (1 - 1e-12)
    assert_arrays_close(exact.eps_exact_one(p, n, box.center_mass, box.rho, 0.5, w, hull=hull),
                        e, rtol=0)


# ---- robust -------------------------------------------------------------------------------
def test_robust_without_noise_is_eps_l1_and_fc(box, rng):
    p, n = random_grasps(box, 60, rng)
    cfg = ScoreConfig(metrics=("robust",), robust_samples=5, **NO_NOISE)
    s = score_grasps(p, n, box.center_mass, box.rho, cfg)
    assert_arrays_close(s.eps_robust, s.eps_l1, atol=1e-12)
    assert (s.p_fc == s.force_closure).all()
    tiny = dataclasses.replace(cfg, sigma_contact_m=1e-9, sigma_normal_deg=1e-7,
                               sigma_mu=1e-9, sigma_com_m=1e-9)
    t = score_grasps(p, n, box.center_mass, box.rho, tiny)
    assert_arrays_close(t.eps_robust, s.eps_l1, atol=1e-6)
    assert 0 < s.force_closure.sum() < len(p)


def test_p_fc_falls_as_noise_grows_on_a_marginal_grasp(box, rng):
    p, n = fc_grasps(box, 40, rng)
    eps = score_grasps(p, n, box.center_mass, box.rho).eps_l1
    k = int(np.argmin(eps))  # the most marginal FC grasp
    base = ScoreConfig(metrics=("robust",), robust_samples=400)
    pf = []
    for f in (0.01, 1.0, 4.0):
        cfg = dataclasses.replace(base, sigma_contact_m=0.005 * f, sigma_normal_deg=2.0 * f,
                                  sigma_mu=0.1 * f, sigma_com_m=0.002 * f)
        pf.append(score_grasps(p[k:k + 1], n[k:k + 1], box.center_mass, box.rho, cfg).p_fc[0])
    assert pf[0] >= pf[1] >= pf[2] and pf[2] < pf[0] - 0.1, pf


def test_robust_values_do_not_depend_on_batch(box, rng):
    p, n = random_grasps(box, 30, rng)
    keys = np.arange(100, 130)
    cfg = ScoreConfig(metrics=("robust",), robust_samples=8, seed=11)
    whole = score_grasps(p, n, box.center_mass, box.rho, cfg, keys)
    for rows in (slice(0, 1), slice(7, 19), slice(29, 30)):
        part = score_grasps(p[rows], n[rows], box.center_mass, box.rho, cfg, keys[rows])
        assert (part.eps_robust == whole.eps_robust[rows]).all()
        assert (part.p_fc == whole.p_fc[rows]).all()
    other = score_grasps(p, n, box.center_mass, box.rho, dataclasses.replace(cfg, seed=12),
                         keys)
    assert (other.eps_robust != whole.eps_robust).any()
