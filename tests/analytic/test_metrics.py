"""Analytic metrics: closed cases, invariances, monotonicity and an independent hull check."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from harness.analytic.friction import cone_edges, tangent_frames
from harness.analytic.metrics import (
    ScoreConfig,
    _separated,
    _separated_exactly,
    epsilon_l1_exact,
    epsilon_l1_qhull_loop,
    force_closure,
    score_grasps,
)
from harness.analytic.wrench import primitive_wrenches
from harness.core.testing import assert_arrays_close, assert_finite
from harness.geometry.loading import load_object

BOX = (0.10, 0.06, 0.04)
NO_LINF = ("l1", "volume")  # the default metrics without eps_linf


@pytest.fixture(scope="module")
def box():
    return load_object("box")


@pytest.fixture(scope="module")
def sphere():
    return load_object("sphere")


def box_two_pairs():
    """Two fingers on +x, two on -x, offset in y and z: the classic FC box grasp."""
    hx = BOX[0] / 2
    p = np.array([[hx, 0.015, 0.01], [hx, -0.015, -0.01],
                  [-hx, 0.015, -0.01], [-hx, -0.015, 0.01]])
    n = np.array([[1, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]], float)
    return p[None], n[None]


def random_grasps(obj, g, rng, n=600):
    s = obj.surface_samples(n)
    idx = np.array([rng.choice(len(s), 4, replace=False) for _ in range(g)])
    return s.points[idx], s.normals[idx]


def fc_random_grasps(obj, g, rng, mu=0.5):
    p, n = random_grasps(obj, 4 * g, rng)
    fc = force_closure(p, n, obj.center_mass, obj.rho, mu)
    assert fc.sum() >= g, "not enough FC grasps in the random pool"
    return p[fc][:g], n[fc][:g]


# ---- friction cones ---------------------------------------------------------------------
def test_cone_edges_have_unit_normal_component_and_friction_ratio(rng):
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    e = cone_edges(n, 0.3, 8)
    normal = np.einsum("gmj,gj->gm", e, -n)
    assert_arrays_close(normal, np.ones_like(normal), atol=1e-12)
    tang = np.linalg.norm(e + n[:, None, :], axis=2)
    assert_arrays_close(tang, np.full_like(tang, 0.3), atol=1e-12)
    t1, t2 = tangent_frames(n)
    assert_arrays_close(np.einsum("gj,gj->g", t1, n), np.zeros(50), atol=1e-12)
    assert_arrays_close(np.cross(t1, t2), n, atol=1e-12)


# ---- known cases ------------------------------------------------------------------------
def test_box_two_opposing_pairs_is_force_closure(box):
    p, n = box_two_pairs()
    s = score_grasps(p, n, box.center_mass, box.rho, ScoreConfig(mu=0.5))
    assert s.force_closure[0] and s.reason[0] == "force_closure"
    assert s.eps_l1[0] > 0.05 and s.volume[0] > 0
    assert_finite(s.eps_l1, s.eps_linf, s.volume)


@pytest.mark.parametrize("mu", [0.1, 0.5, 1.0, 3.0])
def test_four_contacts_on_one_face_are_never_force_closure(box, mu, rng):
    hx = BOX[0] / 2
    yz = rng.uniform(-0.015, 0.015, size=(20, 4, 2))
    p = np.concatenate([np.full((20, 4, 1), hx), yz], axis=2)
    n = np.broadcast_to([1.0, 0, 0], p.shape)
    s = score_grasps(p, n, box.center_mass, box.rho, ScoreConfig(mu=mu))
    assert not s.force_closure.any()
    assert (s.eps_l1 == 0).all() and (s.eps_linf == 0).all() and (s.volume == 0).all()


@pytest.mark.parametrize("mu", [0.0, 1e-9])
def test_frictionless_four_contacts_cannot_be_force_closure(box, sphere, mu, rng):
    p, n = box_two_pairs()
    assert not score_grasps(p, n, box.center_mass, box.rho,
                        ScoreConfig(mu=mu)).force_closure[0]
    p, n = random_grasps(sphere, 200, rng)
    s = score_grasps(p, n, sphere.center_mass, sphere.rho, ScoreConfig(mu=mu))
    assert not s.force_closure.any()
    assert set(s.reason) <= {"not_force_closure", "rank_deficient", "qhull_error"}


def test_degenerate_inputs_get_reasons_not_exceptions(box):
    p, n = box_two_pairs()
    p = np.repeat(p, 4, axis=0)
    n = np.repeat(n, 4, axis=0)
    p[1, 1] = p[1, 0]  # repeated contact
    p[2, 0, 0] = np.nan  # NaN point
    n[3, 2] = 0.0  # zero normal
    s = score_grasps(p, n, box.center_mass, box.rho, ScoreConfig(mu=0.5))
    assert list(s.reason) == ["force_closure", "duplicate_contacts", "non_finite", "non_finite"]
    assert s.force_closure.tolist() == [True, False, False, False]
    assert_finite(s.eps_l1, s.eps_linf, s.volume)
    assert (s.eps_l1[1:] == 0).all()


def test_empty_batch(box):
    s = score_grasps(np.zeros((0, 4, 3)), np.zeros((0, 4, 3)), box.center_mass, box.rho)
    assert len(s) == 0 and s.to_columns()["eps_l1"].shape == (0,)


# ---- agreement with the plain qhull baseline (the screen never lies) ---------------------
@pytest.mark.parametrize("name", ["box", "sphere", "torus", "l_shape"])
def test_batched_scoring_equals_plain_qhull_loop(name, rng):
    obj = load_object(name)
    p, n = random_grasps(obj, 150, rng)
    s = score_grasps(p, n, obj.center_mass, obj.rho, ScoreConfig(mu=0.5, metrics=NO_LINF))
    ref = epsilon_l1_qhull_loop(p, n, obj.center_mass, obj.rho, 0.5)
    assert_arrays_close(s.eps_l1, ref, atol=1e-9)
    assert (s.force_closure == (ref > 0)).all()
    assert 0 < s.force_closure.sum() < len(p)  # both classes present: the test can fail


@pytest.mark.parametrize("name", ["box", "torus", "cup"])
def test_screens_never_reject_a_force_closure_grasp(name, rng):
    """Gilbert's screen and the exact min-norm (NNLS) screen that takes the grasps it
    leaves, against the plain qhull loop: neither certifies an FC grasp, every certificate
    x has all wrenches w . x > 0, and NNLS certifies most non-FC grasps Gilbert leaves
    (407 of 455 in the benchmark's 3,000), each a qhull call saved."""
    obj = load_object(name)
    p, n = random_grasps(obj, 400, rng)
    w = primitive_wrenches(p, n, obj.center_mass, obj.rho, 0.5, 8)
    fc = epsilon_l1_qhull_loop(p, n, obj.center_mass, obj.rho, 0.5) > 1e-9
    gil, x_gil = _separated(w, certificate=True)
    nn, x_nn = _separated_exactly(w[~gil])
    assert fc.sum() >= 20 and (~fc & ~gil).sum() >= 10  # every kind present: can fail
    assert not (gil & fc).any() and not (nn & fc[~gil]).any()
    assert (np.einsum("gqj,gj->gq", w[gil], x_gil[gil]).min(axis=1) > 0).all()
    assert (np.einsum("gqj,gj->gq", w[~gil][nn], x_nn[nn]).min(axis=1) > 0).all()
    assert nn[~fc[~gil]].mean() >= 0.6  # box 0.69, torus 0.89, cup 0.90 at this seed
    # on an FC grasp the min-norm point is the origin: no direction separates it
    assert_finite(x_nn)


def test_nnls_screen_rejects_four_contacts_on_one_face(box, rng):
    hx = BOX[0] / 2
    yz = rng.uniform(-0.015, 0.015, size=(30, 4, 2))
    p = np.concatenate([np.full((30, 4, 1), hx), yz], axis=2)
    n = np.broadcast_to([1.0, 0, 0], p.shape)
    w = primitive_wrenches(p, n, box.center_mass, box.rho, 1.0, 8)
    done, x = _separated_exactly(w)
    assert done.all()
    p2, n2 = box_two_pairs()
    done, _ = _separated_exactly(primitive_wrenches(p2, n2, box.center_mass, box.rho, 0.5, 8))
    assert not done.any()


# ---- invariances --------------------------------------------------------------------------
def test_rigid_motion_invariance(sphere, box, rng):
    for obj in (sphere, box):
        p, n = random_grasps(obj, 25, rng)
        ref = score_grasps(p, n, obj.center_mass, obj.rho, ScoreConfig(mu=0.5))
        R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        t = rng.normal(size=3)
        s = score_grasps(p @ R.T + t, n @ R.T, R @ obj.center_mass + t, obj.rho,
                         ScoreConfig(mu=0.5))
        assert (s.force_closure == ref.force_closure).all()
        assert_arrays_close(s.eps_l1, ref.eps_l1, atol=1e-9)
        assert_arrays_close(s.volume, ref.volume, rtol=1e-6, atol=1e-12)
        # eps_linf is iterated to 1e-10: compare at that accuracy
        assert_arrays_close(s.eps_linf, ref.eps_linf, atol=1e-8)


@pytest.mark.parametrize("scale", [0.01, 3.0, 100.0])
def test_uniform_scaling_invariance(box, scale, rng):
    p, n = random_grasps(box, 60, rng)
    ref = score_grasps(p, n, box.center_mass, box.rho, ScoreConfig(mu=0.5))
    s = score_grasps(p * scale, n, box.center_mass * scale, box.rho * scale,
                     ScoreConfig(mu=0.5))
    assert (s.force_closure == ref.force_closure).all()
    assert_arrays_close(s.eps_l1, ref.eps_l1, atol=1e-9)


def test_scaling_through_load_object(rng):
    a, b = load_object("cylinder"), load_object("cylinder", scale=2.5)
    pa, na = random_grasps(a, 50, rng)
    sa = score_grasps(pa, na, a.center_mass, a.rho, ScoreConfig(mu=0.5))
    sb = score_grasps(pa * 2.5, na, b.center_mass, b.rho, ScoreConfig(mu=0.5))
    assert_arrays_close(sb.eps_l1, sa.eps_l1, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(perm=st.permutations(range(4)), seed=st.integers(0, 10_000))
def test_contact_order_does_not_matter(perm, seed):
    obj = load_object("box")
    p, n = random_grasps(obj, 5, np.random.default_rng(seed))
    cfg = ScoreConfig(mu=0.5, metrics=NO_LINF)
    a = score_grasps(p, n, obj.center_mass, obj.rho, cfg)
    b = score_grasps(p[:, list(perm)], n[:, list(perm)], obj.center_mass, obj.rho, cfg)
    assert_arrays_close(a.eps_l1, b.eps_l1, atol=1e-9)


# ---- monotonicity -------------------------------------------------------------------------
def test_eps_non_decreasing_in_mu(sphere, rng):
    p, n = random_grasps(sphere, 80, rng)
    eps = np.array([score_grasps(p, n, sphere.center_mass, sphere.rho,
                                 ScoreConfig(mu=mu, metrics=NO_LINF)).eps_l1
                    for mu in (0.1, 0.2, 0.35, 0.5, 0.8, 1.2)])
    assert_finite(eps)
    assert (np.diff(eps, axis=0) >= -1e-12).all()
    assert (eps[-1] > eps[0]).sum() > 10  # it really grows for many grasps


def test_more_cone_edges_converge_from_below_to_the_circular_cone(box, rng):
    p, n = fc_random_grasps(box, 6, rng)
    eps = np.array([score_grasps(p, n, box.center_mass, box.rho,
                                 ScoreConfig(mu=0.5, cone_edges=m, metrics=NO_LINF)).eps_l1
                    for m in (4, 8, 16, 32)])
    exact = epsilon_l1_exact(p, n, box.center_mass, box.rho, 0.5)
    assert_finite(eps, exact)
    # 4-gon vertices are 8-gon vertices etc.: nested inscribed cones, so eps is monotone
    assert (np.diff(eps, axis=0) >= -1e-12).all()
    assert (eps[-1] <= exact + 1e-9).all()
    gap = exact - eps  # shrinks towards the limit
    assert (gap[-1] <= gap[0] + 1e-12).all() and np.median(gap[-1]) < 0.1 * np.median(gap[0])
    # circumscribed polygon (mu / cos(pi/m)) bounds the circular cone from above
    w_out = primitive_wrenches(p, n, box.center_mass, box.rho, 0.5, 8, circumscribed=True)
    out = np.array([-ConvexHull(w).equations[:, -1].max() for w in w_out])
    assert (out >= exact - 1e-9).all()


def test_eps_linf_at_least_eps_l1(sphere, rng):
    p, n = fc_random_grasps(sphere, 15, rng)
    s = score_grasps(p, n, sphere.center_mass, sphere.rho, ScoreConfig(mu=0.5))
    assert_finite(s.eps_linf)
    assert (s.eps_linf >= s.eps_l1 - 1e-12).all()
    assert (s.eps_linf <= 4 * s.eps_l1 + 1e-9).all()  # Linf set is inside 4 x the L1 set


@pytest.mark.parametrize("name", ["box", "sphere", "cylinder", "l_shape"])
def test_eps_linf_matches_full_minkowski_hull(name, rng):
    """Independent check on 13 FC grasps per object (52 in all): qhull of all (m+1)^4
    Minkowski sums (each contact: the origin or one of its edges) at m = 3, where that hull
    takes ~0.07 s (at m = 8, 9^4 sums, ~4 s: tests/analytic/test_metrics_exact.py has two)."""
    obj = load_object(name)
    m = 3
    p, n = random_grasps(obj, 200, rng)
    fc = np.flatnonzero(force_closure(p, n, obj.center_mass, obj.rho, 0.5, m))[:13]
    assert len(fc) == 13, "not enough FC grasps in the random pool"
    p, n = p[fc], n[fc]
    s = score_grasps(p, n, obj.center_mass, obj.rho, ScoreConfig(mu=0.5, cone_edges=m))
    assert s.force_closure.all()
    w = primitive_wrenches(p, n, obj.center_mass, obj.rho, 0.5, m).reshape(-1, 4, m, 6)
    ref = []
    for wk in w:
        per = [np.vstack([np.zeros(6), c]) for c in wk]
        sums = (per[0][:, None, None, None] + per[1][None, :, None, None]
                + per[2][None, None, :, None] + per[3][None, None, None, :]).reshape(-1, 6)
        ref.append(-ConvexHull(sums).equations[:, -1].max())
    assert_arrays_close(s.eps_linf, ref, rtol=1e-9)
    assert (s.eps_linf > s.eps_l1).all()  # the sums reach further: not the L1 value


# ---- independent check of the hull: eps is the minimum of the support function -----------
def test_eps_is_min_of_support_function(box, rng):
    p, n = fc_random_grasps(box, 5, rng)
    s = score_grasps(p, n, box.center_mass, box.rho, ScoreConfig(mu=0.5, metrics=NO_LINF))
    w = primitive_wrenches(p, n, box.center_mass, box.rho, 0.5, 8)
    u = rng.normal(size=(100_000, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    for k in range(len(p)):
        h = (w[k] @ u.T).max(axis=0)  # support value h(u) of the wrench set
        assert (s.eps_l1[k] <= h + 1e-12).all()
        eq = ConvexHull(w[k]).equations
        u_star = eq[np.argmax(eq[:, -1]), :6]
        assert_arrays_close([(w[k] @ u_star).max()], [s.eps_l1[k]], atol=1e-12)
