"""Common grasp over a set of objects (Sintov et al. 2013): features, join, cover, pose,
`harness common-grasp`."""

from __future__ import annotations

import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from harness.core.errors import ConfigError
from harness.core.testing import assert_arrays_close
from harness.experiment.common_grasp import check_common, epsilon_l1_of
from harness.geometry.rigid import kabsch
from harness.planners.common_grasp import (
    CommonGraspConfig,
    FeasibleSet,
    NoCommonGraspError,
    find_common_grasps,
    grasp_features,
)
from harness.planners.common_grasp.features import (
    _features_in_order,
    _oriented_orders,
    feature_pass,
    near_tie_orders,
)
from harness.planners.common_grasp.join import (
    QuerySide,
    feature_scale,
    join_sets,
    within_tolerance,
)

MU = 0.5


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def _rigid(points, normals, rng, permute=True):
    """A random proper rigid motion of G grasps, contacts of each grasp reordered."""
    rot = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    t = rng.normal(size=3) * 0.2
    g = len(points)
    perm = (np.array([rng.permutation(4) for _ in range(g)]) if permute
            else np.tile(np.arange(4), (g, 1)))
    rows = np.arange(g)[:, None]
    return points[rows, perm] @ rot.T + t, normals[rows, perm] @ rot.T, rot, t


def _ellipsoid_grasps(rng, g, axes=(0.05, 0.035, 0.025)):
    """g random four-contact grasps on an analytic ellipsoid (points, outward normals)."""
    axes = np.asarray(axes, float)
    u = rng.normal(size=(g, 4, 3))
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    p = u * axes
    n = p / axes ** 2
    return p, n / np.linalg.norm(n, axis=2, keepdims=True)


def _plate_grasps(rng, g, half=(0.04, 0.04, 0.002)):
    """Two contacts on the top face and two on the bottom face of a thin plate."""
    hx, hy, hz = half
    xy = rng.uniform(-1, 1, size=(g, 4, 2)) * (hx, hy)
    z = np.tile([hz, hz, -hz, -hz], (g, 1))
    p = np.concatenate([xy, z[..., None]], axis=2)
    n = np.zeros_like(p)
    n[..., 2] = np.sign(z)
    return p, n


def _body(rho):
    """What the metrics need of an object: its wrench reference point and torque scale."""
    return SimpleNamespace(center_mass=np.zeros(3), rho=float(rho))


def _scored_set(name, points, normals, rho, mu=MU):
    eps = epsilon_l1_of(_body(rho), points, normals, mu, 8)
    return FeasibleSet(name, points, normals, eps)


# ---------------------------------------------------------------------------------------
# feature vectors
# ---------------------------------------------------------------------------------------
def test_features_invariant_to_rigid_motion_and_contact_order(rng):
    p, n = _ellipsoid_grasps(rng, 300)
    f, _ = grasp_features(p, n)
    p2, n2, _, _ = _rigid(p, n, rng)
    f2, _ = grasp_features(p2, n2)
    assert_arrays_close(f2, f, atol=1e-9)


def test_features_of_a_symmetric_grasp_tie_break_is_order_invariant(rng):
    # A regular tetrahedron: every face and edge ties; the canonical choice must not
    # depend on the order the contacts come in (the lexicographic tie-break).
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) * 0.02
    p = np.stack([v[rng.permutation(4)] for _ in range(24)])
    n = p / np.linalg.norm(p, axis=2, keepdims=True)
    p, n, _, _ = _rigid(p, n, rng, permute=False)
    f, _ = grasp_features(p, n)
    assert_arrays_close(f, np.repeat(f[:1], len(f), axis=0), atol=1e-9)


def test_features_differ_beyond_the_tolerance(rng):
    cfg = CommonGraspConfig(mu=MU)
    p, n = _ellipsoid_grasps(rng, 50)
    f, _ = grasp_features(p, n)
    # Uniform scaling changes every distance by the factor and no angle.
    for factor, inside in ((1.03, True), (0.97, True), (1.08, False), (0.9, False)):
        fs, _ = grasp_features(p * factor, n)
        assert within_tolerance(f, fs, cfg).all() == inside, factor
    # Turning one normal by theta in the plane of that normal and one edge changes that
    # normal-edge angle by exactly theta (and no other angle by more).
    tol = cfg.angle_tol_rad
    for theta, inside in ((0.5 * tol, True), (1.5 * tol, False)):
        n2 = n.copy()
        for k in range(len(p)):
            e = p[k, 1] - p[k, 0]
            e /= np.linalg.norm(e)
            a = math.acos(np.clip(n[k, 0] @ e, -1, 1))
            w = e - (n[k, 0] @ e) * n[k, 0]
            w /= np.linalg.norm(w)
            sgn = -1.0 if a + theta < math.pi else 1.0  # away from e, without wrapping
            n2[k, 0] = math.cos(theta) * n[k, 0] + sgn * math.sin(theta) * w
        fn, _ = grasp_features(p, n2)
        assert within_tolerance(f, fn, cfg).all() == inside, theta


def test_join_is_complete_against_brute_force_over_contact_orders(rng):
    # Copies perturbed by ~1.5 %: some fall outside the tolerance, and for some the
    # canonical order flips (near-tied faces / edges). The join must find exactly the
    # copies that match in *some* orientation-preserving order of the contacts.
    cfg = CommonGraspConfig(mu=MU, angle_tol_deg=10.0)
    p, n = _ellipsoid_grasps(rng, 1500)
    q = p * (1 + 0.015 * rng.uniform(-1, 1, size=p.shape))
    m = n + 0.01 * rng.normal(size=n.shape)
    m /= np.linalg.norm(m, axis=2, keepdims=True)
    q, m, _, _ = _rigid(q, m, rng)
    fa, _ = grasp_features(p, n)
    fb, _ = grasp_features(q, m)
    orders = _oriented_orders(p)
    truth = np.zeros(len(p), bool)
    for k in range(12):
        truth |= within_tolerance(_features_in_order(p, n, orders[:, k]), fb, cfg)
    a, b = join_sets(FeasibleSet("a", p, n), fb, cKDTree(fb / feature_scale(cfg)), cfg)
    found = np.zeros(len(p), bool)
    found[a[a == b]] = True
    assert 0.5 < truth.mean() < 1.0
    np.testing.assert_array_equal(found, truth)
    # Canonical order alone would miss some of them (the near-tie orders matter).
    assert (truth & ~within_tolerance(fa, fb, cfg)).any()


def test_blocked_feature_pass_and_gathered_orders_are_the_batch_values_bit_for_bit(
        rng, monkeypatch):
    # The search computes features in blocks and keeps near-tie orders as codes into the
    # canonical features; the join's decisions are exact comparisons, so these must be the
    # very bits of the one-batch computation (identical tables before and after).
    import harness.planners.common_grasp.features as pc
    cfg = CommonGraspConfig(mu=MU)
    p, n = _ellipsoid_grasps(rng, 1003)
    pr, nr = _plate_grasps(rng, 200)  # near-tied faces: several near-tie orders each
    p, n = np.concatenate([p, pr]), np.concatenate([n, nr])
    f, o = grasp_features(p, n)
    qr, qo = near_tie_orders(p, cfg.distance_tol)
    fq = _features_in_order(p[qr], n[qr], qo)
    monkeypatch.setattr(pc, "FEATURE_BLOCK", 64)  # 19 blocks of 63 or 64 grasps
    fb, ob, rows, codes = feature_pass(p, n, cfg.distance_tol)
    assert fb.tobytes() == f.tobytes()
    np.testing.assert_array_equal(ob, o)
    np.testing.assert_array_equal(rows, qr)
    side = QuerySide.build(rows, codes, fb, cfg)
    assert side.features().tobytes() == fq.tobytes()
    assert side.tree.data.tobytes() == (fq[:, :6] / feature_scale(cfg)[:6]).tobytes()
    some = np.unique(qr[::3])
    sub = side.restrict(some, cfg)
    keep = np.isin(qr, some)
    assert sub.features().tobytes() == fq[keep].tobytes()


# ---------------------------------------------------------------------------------------
# the search
# ---------------------------------------------------------------------------------------
def test_same_object_twice_and_a_moved_copy_share_every_feasible_grasp(rng):
    cfg = CommonGraspConfig(mu=MU, q_min=0.02, max_configs=10 ** 6)
    p, n = _ellipsoid_grasps(rng, 400)
    a = _scored_set("a", p, n, 0.05)
    feasible = np.flatnonzero(a.eps >= cfg.q_min)
    assert len(feasible) >= 10
    shuffle = rng.permutation(len(p))
    p2, n2, rot, t = _rigid(p[shuffle], n[shuffle], rng)
    # The metrics are invariant too: the moved copy's eps, with its com moved along.
    moved = SimpleNamespace(center_mass=t, rho=0.05)
    b = FeasibleSet("b", p2, n2, epsilon_l1_of(moved, p2, n2, MU, 8))
    assert_arrays_close(b.eps, a.eps[shuffle], atol=1e-9)
    for other in (FeasibleSet("same", p, n, a.eps), b):
        res = find_common_grasps([a, other], cfg)
        anchors = {c.anchor[1] for c in res.common if c.anchor[0] == 0}
        assert anchors == set(feasible.tolist())
        assert all(c.covers == {0, 1} and c.min_eps >= cfg.q_min for c in res.common)
        assert len(res.cover) == 1 and res.cover[0].covers == {0, 1}


def test_sphere_and_thin_plate_have_no_common_grasp(rng):
    cfg = CommonGraspConfig(mu=MU, q_min=0.001, distance_tol=0.01, angle_tol_deg=5.0)
    ps, ns = _ellipsoid_grasps(rng, 400, axes=(0.04, 0.04, 0.04))
    pp, npl = _plate_grasps(rng, 400)
    sphere = _scored_set("sphere", ps, ns, 0.04)
    plate = _scored_set("plate", pp, npl, math.hypot(0.04, 0.04, 0.002))
    assert (sphere.eps >= cfg.q_min).sum() > 10 and (plate.eps >= cfg.q_min).sum() > 10
    res = find_common_grasps([sphere, plate], cfg)
    assert res.common == () and res.stats["pairs"] == 0
    assert all(len(c.covers) == 1 for c in res.cover)
    with pytest.raises(NoCommonGraspError, match="no common grasp.*sphere, plate"):
        check_common(res, cfg)


def test_two_configurations_cover_three_objects(rng):
    # a and b: one ellipsoid (b a moved copy); c: a sphere three times larger, whose
    # contact distances are nowhere within 5 % of the ellipsoid's.
    cfg = CommonGraspConfig(mu=MU, q_min=0.02)
    p, n = _ellipsoid_grasps(rng, 300)
    a = _scored_set("a", p, n, 0.05)
    p2, n2, _, t = _rigid(p, n, rng)
    b = FeasibleSet("b", p2, n2, epsilon_l1_of(SimpleNamespace(center_mass=t, rho=0.05), p2,
                                               n2, MU, 8))
    ps, ns = _ellipsoid_grasps(rng, 300, axes=(0.15, 0.15, 0.15))
    c = _scored_set("c", ps, ns, 0.15)
    res = find_common_grasps([a, b, c], cfg)
    assert res.common == ()
    assert [set(x.covers) for x in res.cover] == [{0, 1}, {2}]
    check_common(res, cfg)  # a partial cover is an answer, not an error


def test_lazy_scoring_scores_only_matched_grasps(rng):
    cfg = CommonGraspConfig(mu=MU, q_min=0.02)
    p, n = _ellipsoid_grasps(rng, 200)
    ps, ns = _ellipsoid_grasps(rng, 200, axes=(0.15, 0.15, 0.15))
    sets = [FeasibleSet("a", p, n), FeasibleSet("b", p, n), FeasibleSet("c", ps, ns)]
    bodies = [_body(0.05), _body(0.05), _body(0.15)]
    calls = []

    def score(k, rows):
        calls.append((k, len(rows)))
        return epsilon_l1_of(bodies[k], sets[k].points[rows], sets[k].normals[rows], MU, 8)

    res = find_common_grasps(sets, cfg, score=score)
    eager = find_common_grasps([_scored_set(s.name, s.points, s.normals, bodies[k].rho)
                         for k, s in enumerate(sets)], cfg)
    assert [c.anchor for c in res.common] == [c.anchor for c in eager.common]
    assert_arrays_close([c.min_eps for c in res.common], [c.min_eps for c in eager.common])


def test_sets_of_sample_indices_give_the_search_of_their_coordinates(rng):
    # FeasibleSet.from_samples keeps contacts as sample indices (what a planner's grasps
    # are); gathered, they are the coordinates, and the search finds the same answer.
    cfg = CommonGraspConfig(mu=MU, q_min=0.02)
    samples, normals = _ellipsoid_grasps(rng, 60)  # 240 surface samples
    samples, normals = samples.reshape(-1, 3), normals.reshape(-1, 3)
    idx = np.array([rng.choice(len(samples), 4, replace=False) for _ in range(300)])
    dense = FeasibleSet("a", samples[idx], normals[idx])
    lazy = FeasibleSet.from_samples("a", idx, samples, normals)
    assert len(lazy) == 300 and lazy.points.shape == (300, 4, 3)
    assert np.asarray(lazy.points).tobytes() == dense.points.tobytes()
    assert lazy.normals[7].tobytes() == dense.normals[7].tobytes()
    assert lazy.points[5:9].tobytes() == dense.points[5:9].tobytes()
    rot = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    t = rng.normal(size=3) * 0.2
    p2, n2 = samples @ rot.T + t, normals @ rot.T
    moved = FeasibleSet.from_samples("b", idx[::-1], p2, n2)
    body = [_body(0.05), SimpleNamespace(center_mass=t, rho=0.05)]

    def score_of(sets):
        return lambda k, rows: epsilon_l1_of(body[k], sets[k].points[rows],
                                             sets[k].normals[rows], MU, 8)

    runs = []
    for sets in ([dense, FeasibleSet("b", p2[idx[::-1]], n2[idx[::-1]])], [lazy, moved]):
        r = find_common_grasps(sets, cfg, score=score_of(sets))
        runs.append(([(c.anchor, c.matches, c.eps) for c in r.common + r.cover],
                     {k: v for k, v in r.stats.items() if not k.startswith("time")}))
    assert runs[0] == runs[1] and len(runs[0][0]) > 1
    with pytest.raises(ConfigError, match="indices must be in"):
        FeasibleSet.from_samples("c", idx + len(samples), samples, normals)


def test_lazy_levels_give_the_greedy_cover_over_every_configuration(rng):
    # An ellipsoid's grasps, a moved copy, and two copies perturbed by ~1.5 % (each grasp
    # of those is within the tolerance or not): anchors at levels 4, 3 and 2.
    cfg = CommonGraspConfig(mu=MU, q_min=0.02, angle_tol_deg=10.0)
    p, n = _ellipsoid_grasps(rng, 120)
    sets = [FeasibleSet("a", p, n)]
    q, m, _, _ = _rigid(p, n, rng)
    sets.append(FeasibleSet("b", q, m))
    for name in "cd":
        q = p * (1 + 0.015 * rng.uniform(-1, 1, size=p.shape))
        m = n + 0.01 * rng.normal(size=n.shape)
        m /= np.linalg.norm(m, axis=2, keepdims=True)
        sets.append(FeasibleSet(name, q, m))
    body = _body(0.05)

    def scorer(counter):
        def score(k, rows):
            counter[k] += len(rows)
            # eps is invariant to the rigid motion of b (its wrench reference moved too)
            return epsilon_l1_of(body, sets[0].points[rows] if k == 1 else sets[k].points[rows],
                                 sets[0].normals[rows] if k == 1 else sets[k].normals[rows],
                                 MU, 8)
        return score

    lazy_n, full_n = [0] * 4, [0] * 4
    lazy = find_common_grasps(sets, cfg, score=scorer(lazy_n))
    full = find_common_grasps(sets, cfg, score=scorer(full_n), all_levels=True)
    assert min(full.stats[f"anchors_level_{lv}"] for lv in (2, 3, 4)) > 0
    assert full.stats["levels_evaluated"] == "4;3;2" and full.stats["joins"] == "all pairs"
    # A common grasp decides the cover: found by the common-first joins, nothing else.
    assert lazy.stats["levels_evaluated"] == "4" and lazy.stats["joins"] == "common first"
    assert lazy.stats["anchors_level_4"] == full.stats["anchors_level_4"]
    assert lazy.stats["pairs"] < full.stats["pairs"]
    assert lazy.common and [(c.anchor, c.matches, c.candidates) for c in lazy.common] == \
        [(c.anchor, c.matches, c.candidates) for c in full.common]
    assert [(c.anchor, sorted(c.covers)) for c in lazy.cover] == \
        [(c.anchor, sorted(c.covers)) for c in full.cover]
    assert sum(lazy_n) < sum(full_n)  # levels 3 and 2 were never scored


def test_kabsch_recovers_a_rigid_motion(rng):
    src = rng.normal(size=(4, 3))
    rot = Rotation.random(random_state=3).as_matrix()
    r, t, res = kabsch(src, src @ rot.T + [1.0, 2.0, 3.0])
    assert_arrays_close(r, rot, atol=1e-9)
    assert_arrays_close(t, [1.0, 2.0, 3.0], atol=1e-9)
    assert res < 1e-9


def test_config_is_validated():
    from harness.core.errors import ConfigError
    with pytest.raises(ConfigError, match="distance_tol"):
        CommonGraspConfig(distance_tol=0.0)
    with pytest.raises(ConfigError, match="q_min"):
        CommonGraspConfig(q_min=-1)
    assert CommonGraspConfig(mu=0.6).angle_tol_rad == pytest.approx(math.atan(0.6))


def test_cli_flags_are_the_config_fields_with_their_defaults():
    """One place of defaults: every flag of `harness common-grasp` but its own is a
    declared CommonGraspConfig field (harness.cli.flags), every field but the
    [common_grasp]-only ones has its flag, and --help shows the field's default."""
    import argparse
    import dataclasses

    from harness.cli.app import build_parser
    from harness.core.params import default_text
    sub = next(a for a in build_parser()._actions
               if isinstance(a, argparse._SubParsersAction)).choices["common-grasp"]
    fields = {f.name: f.default for f in dataclasses.fields(CommonGraspConfig)}
    own = {"help", "objects", "scale", "out", "quiet"}
    flags = {a.dest.split("__")[-1]: a for a in sub._actions
             if a.option_strings and a.dest not in own}
    assert all(a.dest.startswith("search__") and a.default is None for a in flags.values())
    assert set(fields) - set(flags) == {"objects", "plan_times_s", "grasp_sweep"}
    assert set(flags) <= set(fields)
    for name, action in flags.items():
        assert f"default {default_text(fields[name])};" in action.help, name


def test_the_parameter_table_is_the_declarations():
    from pathlib import Path

    from harness.core.testing import assert_table_is_declared
    assert_table_is_declared(Path(__file__).resolve().parents[2] / "docs" / "common_grasp.md",
                             "common_grasp", [CommonGraspConfig])


def test_cli_flags_build_the_config_the_command_runs():
    from harness.cli.app import build_parser
    from harness.cli.common_grasp import _OWN, _owners
    from harness.cli.flags import given
    args = build_parser("common-grasp").parse_args(
        ["common-grasp", "--objects", "box", "cylinder", "--out", "o", "--q-min", "0.2",
         "--no-shake", "--max-members", "0"])
    kw = given(args, _owners(), skip=_OWN)["search"]
    assert kw == {"q_min": 0.2, "shake": False, "max_members": 0}
    c = CommonGraspConfig(objects=("box", "cylinder"), **kw)
    assert (c.q_min, c.shake, c.pictures, c.max_members) == (0.2, False, True, 0)


# ---------------------------------------------------------------------------------------
# posing on an object, and `harness common-grasp`
# ---------------------------------------------------------------------------------------
def _box_grasp():
    """Four contacts on the faces of the built-in box (0.10 x 0.06 x 0.04 m, centred)."""
    p = np.array([[0.05, 0.01, 0.0], [-0.05, -0.01, 0.005], [0.01, 0.03, -0.01],
                  [-0.01, -0.03, 0.01]])
    n = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])
    return p, n


def test_pose_on_a_moved_copy_has_zero_residual_and_lands_on_the_surface(rng, monkeypatch):
    # and without rtree, which a plain `pip install .` does not bring (trimesh.proximity
    # needs it: `harness common-grasp` must run on a fresh install)
    import sys
    monkeypatch.setitem(sys.modules, "rtree", None)
    from harness.geometry.loading import load_object, mesh_from_arrays
    from harness.planners.common_grasp import gripper_frame, pose_configuration

    box = load_object("box")
    p, n = _box_grasp()
    order = grasp_features(p[None], n[None])[1][0]
    t = gripper_frame(p[order])
    cfg_p, cfg_n = p[order] @ t[:3, :3].T + t[:3, 3], n[order] @ t[:3, :3].T
    rot = Rotation.random(random_state=5).as_matrix()
    shift = np.array([0.3, -0.1, 0.2])
    moved = mesh_from_arrays("box_moved", box.vertices @ rot.T + shift, box.faces)
    perm = rng.permutation(4)
    posed = pose_configuration(moved, cfg_p, cfg_n, (p @ rot.T + shift)[perm], (n @ rot.T)[perm],
                               CommonGraspConfig(mu=MU))
    assert posed.fit_residual_m < 1e-9 and posed.snap_max_m < 1e-9
    assert posed.normal_dev_max_deg < 1e-4
    assert_arrays_close(np.sort(posed.points, axis=0), np.sort(p @ rot.T + shift, axis=0),
                        atol=1e-9)
    e0 = epsilon_l1_of(box, p[None], n[None], MU, 8)
    e1 = epsilon_l1_of(moved, posed.points[None], posed.normals[None], MU, 8)
    assert e0[0] > 0
    assert_arrays_close(e1, e0, rtol=1e-6)


@pytest.mark.slow
def test_cli_common_grasp_end_to_end(tmp_path, capsys):
    import pandas as pd

    from harness.cli.app import main
    out = tmp_path / "common"
    rc = main(["common-grasp", "--objects", "box", "cylinder", "--grasps-per-object", "3000",
               "--plan-time-s", "1", "--samples", "300", "--configs", "1", "--mu", "0.6", "--quiet",
               "--out", str(out)])
    assert rc == 0
    common = pd.read_csv(out / "common.csv")
    configs = pd.read_csv(out / "configs.csv")
    assert len(configs) == 1 and set(common["object"]) == {"box", "cylinder"}
    covered = common[common["covered"]]
    assert (covered["eps_matched"] >= 0.1).all()
    assert covered["trials"].min() > 0 and covered["hold_rate"].between(0, 1).all()
    assert (out / "common.md").read_text().startswith("# Common grasp")
    assert (out / "config_1.png").stat().st_size > 10_000
    # No common grasp at an impossible tolerance: one line, exit 2.
    rc = main(["common-grasp", "--objects", "sphere", "box", "--grasps-per-object", "500",
               "--plan-time-s", "0.3", "--samples", "200", "--distance-tol", "0.001",
               "--angle-tol-deg", "1",
               "--no-shake", "--quiet", "--out", str(tmp_path / "none")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0
    assert err.startswith("harness common-grasp: error: no common grasp")
    # The old name is refused with one line naming the new one.
    assert main(["common", "--objects", "box", "sphere"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "harness common: error: the command is now `harness common-grasp`"


def test_no_common_message_says_the_anchors_matched_but_none_was_feasible(rng):
    """The same grasps on two objects (every anchor matches within the tolerance), but b's
    grasps all score eps 0 < q_min: the message must not read as a contradiction (anchors
    reach every object, yet no common grasp) and names the caller's settings."""
    cfg = CommonGraspConfig(mu=MU, q_min=0.02)
    p, n = _ellipsoid_grasps(rng, 200)
    a = _scored_set("a", p, n, 0.05)
    b = FeasibleSet("b", p, n, np.zeros(len(p)))  # same geometry, none feasible
    res = find_common_grasps([a, b], cfg)
    assert res.stats["anchors_level_2"] >= len(p) and res.common == ()
    with pytest.raises(NoCommonGraspError) as cli:
        check_common(res, cfg)
    msg = str(cli.value)
    assert "anchors match grasps of all 2 objects" in msg and "but none is feasible" in msg
    assert "eps_l1 >= q_min = 0.02" in msg and "b: 0" in msg
    assert "--q-min" in msg and "--grasps-per-object" in msg and "common_grasp." not in msg
    with pytest.raises(NoCommonGraspError) as section:
        check_common(res, cfg, "config")
    msg = str(section.value)
    assert "common_grasp.q_min" in msg and "common_grasp.grasps_per_object" in msg
    assert "--" not in msg
    unknown = re.escape("wording 'toml' unknown; allowed: cli | config")
    with pytest.raises(ConfigError, match=unknown):
        check_common(res, cfg, "toml")


def test_no_feasible_grasp_anywhere_names_the_callers_settings(rng):
    """find_common_grasps' 'no object has a feasible grasp' reaches the caller in its
    wording."""
    from harness.experiment.common_grasp import run_common_grasp
    from harness.geometry.loading import load_object
    from harness.planners.config import PlanConfig
    cfg = CommonGraspConfig(mu=MU, q_min=0.5)
    p, n = _ellipsoid_grasps(rng, 50)
    objs = [load_object("box"), load_object("sphere")]
    sets = [FeasibleSet(o.name, p, n, np.zeros(len(p))) for o in objs]
    for wording, flag in (("cli", "--q-min"), ("config", "common_grasp.q_min")):
        with pytest.raises(NoCommonGraspError) as exc:
            run_common_grasp(objs, cfg, PlanConfig(mu=MU), sets=sets, wording=wording)
        msg = str(exc.value)
        assert msg.startswith("no common grasp: no object has a feasible grasp"), msg
        assert "q_min = 0.5" in msg and flag in msg and "50, 50 candidates" in msg, msg
