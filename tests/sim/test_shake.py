"""The shake protocol in real MuJoCo: force-closure grasps hold, grasps missing a wrench
direction fail in it, the squeeze alone neither moves the object nor counts as held, the
grip force is what was asked for, hold rates move the right way with magnitude and mu,
and the trial table is deterministic."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from harness.analytic.grip import contact_frames, grip_forces
from harness.core.errors import ConfigError
from harness.core.grasps import GraspSet, read_grasps, write_grasps
from harness.core.testing import assert_arrays_close, assert_finite
from harness.geometry.loading import load_object
from harness.sim.disturbances import AXIS_LABELS, disturbance_directions
from harness.sim.hand import HandConfig
from harness.sim.protocol import ControllerConfig, ShakeConfig
from harness.sim.scene import SceneConfig
from harness.sim.shake import CONTROL_LABEL, TRIAL_COLUMNS, settle_grasp, shake_grasps

# Two opposing pairs on the box's +-x faces (box 10 x 6 x 4 cm, com at the origin).
BOX_P = np.array([[0.05, 0.015, 0.01], [0.05, -0.015, -0.01],
                  [-0.05, 0.015, -0.01], [-0.05, -0.015, 0.01]])
BOX_N = np.array([[1.0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]])
# The same faces, but all four tips within 1 mm of the x axis: the only torque about x is
# friction on a 1 mm lever (point contacts have no torsional friction).
AXIS_P = np.array([[0.05, 0.001, 0], [0.05, -0.001, 0], [-0.05, 0.001, 0], [-0.05, -0.001, 0]])


def score_grasps(points, normals, com, rho, mu=0.5):
    from harness.analytic import metrics
    return metrics.score_grasps(points, normals, com, rho, metrics.ScoreConfig(mu=mu))


def _shake(obj, gs, scene=None, **shake):
    return shake_grasps(obj, gs, scene or SceneConfig(), ShakeConfig.of(**shake))


def _disturbed(df):
    """The rows of disturbance trials (the zero-disturbance control row removed)."""
    return df[~df.control].reset_index(drop=True)


def _one(p, n, name="box") -> GraspSet:
    return GraspSet(np.full((1, 4), -1), np.asarray(p)[None], np.asarray(n)[None], object=name)


@pytest.fixture(scope="module")
def box():
    return load_object("box")


def test_fc_box_grasp_holds_small_disturbances_in_all_12_directions(box):
    sc = score_grasps(BOX_P[None], BOX_N[None], box.center_mass, box.rho, mu=0.5)
    assert sc.force_closure[0] and sc.eps_l1[0] > 0.05
    full = _shake(box, _one(BOX_P, BOX_N), magnitudes=(0.1, 0.25))
    assert len(full) == 25 and list(full.columns) == TRIAL_COLUMNS
    ctrl = full[full.control]
    assert len(ctrl) == 1 and ctrl.direction.iloc[0] == CONTROL_LABEL and ctrl.held.all()
    assert ctrl.magnitude.iloc[0] == 0.0
    df = _disturbed(full)
    assert set(df.direction) == set(AXIS_LABELS)
    assert df.held.all(), df[~df.held][["direction", "magnitude", "status"]]
    assert (df.status == "held").all() and not df.unstable.any()
    assert_finite(df[["translation_m", "rotation_deg", "max_penetration_m"]].to_numpy())
    assert (df.translation_m < 0.01).all() and (df.rotation_deg < 10).all()
    # Applied wrench: |f| = m * grip on force axes, |tau| = m * grip * rho on torque axes.
    f = np.linalg.norm(df[["fx", "fy", "fz"]].to_numpy(), axis=1)
    t = np.linalg.norm(df[["tx", "ty", "tz"]].to_numpy(), axis=1)
    is_force = df.direction.str.contains("f").to_numpy()
    assert_arrays_close(f[is_force], 10.0 * df.magnitude[is_force], rtol=1e-12)
    # (rho of the scene frame: its 2**-32 m grid moves the vertices by < 1.2e-10 m, so
    # rho and the mass differ from the object frame's by ~1e-9: harness.sim.frame)
    assert_arrays_close(t[~is_force], 10.0 * box.rho * df.magnitude[~is_force], rtol=1e-8)


@pytest.mark.parametrize("grip", [5.0, 10.0, 20.0])
def test_settle_moves_less_than_1mm_and_normal_force_is_the_grip(box, grip):
    import mujoco
    sim, rec = settle_grasp(box, BOX_P, BOX_N, SceneConfig(hand=HandConfig(grip_force_n=grip)),
                            ShakeConfig())
    assert rec["status"] == "settled" and rec["grip_balanced"]
    assert rec["settle_translation_m"] < 1e-3
    assert rec["settle_rotation_deg"] < 1.0
    # Steady normal force per fingertip from MuJoCo's contact forces (mj_contactForce).
    m, d = sim.m, sim.d
    tips = list(sim.info.finger_geoms)
    normal = np.zeros(4)
    f6 = np.zeros(6)
    for k in range(d.ncon):
        for g in (d.contact.geom1[k], d.contact.geom2[k]):
            if g in tips:
                mujoco.mj_contactForce(m, d, k, f6)
                normal[tips.index(g)] += f6[0]
    assert_arrays_close(normal, np.full(4, grip), rtol=0.10)
    # ... and it stays there: 0.2 s more without disturbance changes nothing.
    mujoco.mj_step(m, d, 100)
    assert_arrays_close(sim.finger_normal_forces(), np.full(4, grip), rtol=0.10)


def test_balanced_grip_is_an_internal_force_in_the_cones(box):
    """grip_forces returns forces in equilibrium (zero net wrench) inside the used cone."""
    ss = box.surface_samples(300, seed=0)
    rng = np.random.default_rng(3)
    idx = rng.integers(0, len(ss), (300, 4))
    # Wide normal-force bounds: then every grasp that is FC with the cones the planner may
    # use (friction_use * mu; some margin on epsilon) must get a balanced grip.
    mu, use, grip = 0.5, 0.9, 10.0
    sc = score_grasps(ss.points[idx], ss.normals[idx], box.center_mass, box.rho, mu=use * mu)
    checked = 0
    for g in np.flatnonzero(sc.force_closure & (sc.eps_l1 > 0.02))[:10]:
        p, n = ss.points[idx[g]], ss.normals[idx[g]]
        f, ok = grip_forces(p, n, box.center_mass, box.rho, grip, mu, use, (0.01, 3.0))
        assert ok
        world = np.einsum("ik,ikc->ic", f, contact_frames(n))
        assert_arrays_close(world.sum(0), np.zeros(3), atol=1e-9)
        assert_arrays_close(np.cross(p - box.center_mass, world).sum(0), np.zeros(3),
                            atol=1e-9)
        assert np.all(np.linalg.norm(f[:, 1:], axis=1) <= use * mu * f[:, 0] + 1e-9)
        assert_arrays_close(f[:, 0].mean(), grip, rtol=1e-9)
        checked += 1
    assert checked == 10


def test_grasp_without_torque_about_its_axis_fails_only_there(box):
    sc = score_grasps(AXIS_P[None], BOX_N[None], box.center_mass, box.rho, mu=0.5)
    assert sc.eps_l1[0] < 0.02  # (nearly) no resistance to one wrench direction
    df = _disturbed(_shake(box, _one(AXIS_P, BOX_N), magnitudes=(0.25,)))
    by = df.set_index("direction")
    assert not by.loc["+tx", "held"] and not by.loc["-tx", "held"]
    assert by.loc["+tx", "rotation_deg"] > 10
    for lab in ("+fx", "-fx", "+fy", "-fy", "+fz", "-fz", "+ty", "-ty", "+tz", "-tz"):
        assert by.loc[lab, "held"], lab


def test_hemisphere_grasp_on_sphere_never_holds():
    """All four tips on the upper half of the sphere, 45 deg up: every normal pushes down,
    no internal force exists (not FC), and the squeeze pushes the sphere away (-z)."""
    sph = load_object("sphere")
    lat, az = np.radians(45), np.radians([0, 90, 180, 270])
    n = np.stack([np.cos(lat) * np.cos(az), np.cos(lat) * np.sin(az), np.full(4, np.sin(lat))],
                 axis=1)
    p = 0.04 * n
    sc = score_grasps(p[None], n[None], sph.center_mass, sph.rho, mu=0.5)
    assert not sc.force_closure[0]
    _, ok = grip_forces(p, n, sph.center_mass, sph.rho, 10.0, 0.5)
    assert not ok
    df = _shake(sph, _one(p, n, "sphere"), magnitudes=(0.25,))
    assert not df.held.any()
    assert (df.status == "settle_failed").all() and not df.settled.any()
    assert (df.settle_translation_m > 1e-3).all()


def test_fingertips_1cm_off_the_surface_never_hold(box):
    off = BOX_P + 0.01 * BOX_N   # tips start and aim 1 cm outside the faces
    # The contact-geometry check flags it before any simulation ...
    df = _shake(box, _one(off, BOX_N), magnitudes=(0.0, 0.25))
    assert not df.held.any() and (df.status == "geometry_mismatch").all()
    assert_arrays_close(df.geometry_distance_m, np.full(len(df), 0.01), rtol=1e-6)
    # ... and with that check off, the simulation finds the tips do not touch.
    df = _shake(box, _one(off, BOX_N), magnitudes=(0.0, 0.25), geometry_tol_m=0.05)
    assert not df.held.any()
    assert (df.status == "no_contact").all()
    # (the one force-feedback step may push at most force_correction_max_m = 1 mm in)
    assert (df.grip_force_max_n < 0.15 * 10.0).all()
    # The trials were not run: NaN measurements, documented in docs/protocol.md.
    assert df.translation_m.isna().all()


def test_same_inputs_give_identical_tables(box):
    gs = GraspSet(np.full((2, 4), -1), np.stack([BOX_P, AXIS_P]), np.stack([BOX_N, BOX_N]),
                  grasp_ids=np.array([7, 3]))
    cfg = ShakeConfig.of(magnitudes=(0.5,), directions="axes+random:2", seed=11)
    a = shake_grasps(box, gs, SceneConfig(), cfg)
    b = shake_grasps(box, gs, SceneConfig(), cfg)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert len(a) == 2 * 15
    # Random directions depend on (seed, grasp_id) only.
    r7 = a[(a.grasp_id == 7) & a.direction.str.startswith("r")]
    r3 = a[(a.grasp_id == 3) & a.direction.str.startswith("r")]
    assert not np.allclose(r7[["fx", "fy", "fz"]].to_numpy(), r3[["fx", "fy", "fz"]].to_numpy())


def test_random_directions_are_unit_and_seeded():
    cfg = ShakeConfig.of(directions="axes+random:50", seed=5)
    u, labels = disturbance_directions(cfg, 4)
    assert u.shape == (62, 6) and labels[:12] == list(AXIS_LABELS) and labels[12] == "r0"
    assert_arrays_close(np.linalg.norm(u, axis=1), np.ones(62), rtol=1e-12)
    u2, _ = disturbance_directions(cfg, 4)
    assert np.array_equal(u, u2)
    u3, _ = disturbance_directions(ShakeConfig.of(directions="axes+random:50", seed=6), 4)
    assert not np.allclose(u[12:], u3[12:])


def test_absurd_wrench_is_never_held(box):
    df = _disturbed(_shake(box, _one(BOX_P, BOX_N), magnitudes=(1e5,)))
    assert not df.held.any()
    assert df.status.isin(["unstable", "dropped"]).all()
    ok = ~df.unstable
    assert_finite(df.loc[ok, ["translation_m", "rotation_deg", "max_penetration_m"]].to_numpy())
    assert df.loc[df.unstable, "translation_m"].isna().all()


def test_bisection_brackets_the_breaking_magnitude(box):
    df = _disturbed(_shake(box, _one(AXIS_P, BOX_N), mode="bisect", bisect_max=4.0,
                           bisect_iters=5)).set_index("direction")
    assert len(df) == 12
    res = 4.0 / 2**5
    for lab, row in df.iterrows():
        if math.isnan(row.break_magnitude):
            assert row.held and row.magnitude == 4.0, lab
        else:
            assert 0 <= row.magnitude < row.break_magnitude <= 4.0, lab
            assert_arrays_close(row.break_magnitude - row.magnitude, res, rtol=1e-12)
    # The axis grasp's weak direction breaks far earlier than a force direction.
    assert df.loc["+tx", "break_magnitude"] < 0.25
    assert df.loc["+fx", "magnitude"] > 4 * df.loc["+tx", "break_magnitude"]
    # Check the bracket: held at magnitude, not held at break (fixed-mode rerun).
    lo, hi = df.loc["+fy", "magnitude"], df.loc["+fy", "break_magnitude"]
    fixed = _shake(box, _one(AXIS_P, BOX_N), magnitudes=(lo, hi))
    fy = fixed[fixed.direction == "+fy"].set_index("magnitude")
    assert fy.loc[lo, "held"] and not fy.loc[hi, "held"]


def _fc_grasps(obj, mu, count, seed=1):
    ss = obj.surface_samples(400, seed=0)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(ss), (20 * count, 4))
    sc = score_grasps(ss.points[idx], ss.normals[idx], obj.center_mass, obj.rho, mu=mu)
    rows = np.flatnonzero(sc.force_closure)[:count]
    assert len(rows) == count
    return GraspSet(idx[rows], ss.points[idx[rows]], ss.normals[idx[rows]], object=obj.name)


@pytest.mark.slow
def test_hold_rate_falls_with_magnitude_and_rises_with_mu(box):
    """30 random FC grasps (FC at the lower mu), 4 random directions, 4 magnitudes.

    Margins: the hold rate over 120 (grasp, direction) pairs may rise by at most 0.05
    between consecutive magnitudes (dynamic effects), must fall by >= 0.3 from 0.25 to 2
    at the higher mu, and the higher mu must hold >= as often at every magnitude
    (margin 0.05) and >= 0.2 more on average.
    """
    mags = (0.25, 0.5, 1.0, 2.0)
    gs = _fc_grasps(box, mu=0.4, count=30)
    rates = {}
    flips = {}
    for mu in (0.4, 0.8):
        df = _disturbed(_shake(box, gs, SceneConfig(mu=mu), magnitudes=mags,
                               directions="random:4"))
        assert not df.unstable.any()
        rates[mu] = df.groupby("magnitude").held.mean().reindex(mags).to_numpy()
        # Per (grasp, direction): held at a larger magnitude but not at a smaller one.
        h = df.pivot_table(index=["grasp_id", "direction"], columns="magnitude",
                           values="held", aggfunc="first").to_numpy(bool)
        flips[mu] = float(np.mean(np.any(h[:, 1:] & ~h[:, :-1], axis=1)))
    for mu, r in rates.items():
        assert np.all(np.diff(r) <= 0.05), (mu, r)
        assert flips[mu] <= 0.05, (mu, flips[mu])
    assert rates[0.8][0] - rates[0.8][-1] >= 0.3, rates
    assert np.all(rates[0.8] >= rates[0.4] - 0.05), rates
    assert np.mean(rates[0.8] - rates[0.4]) >= 0.2, rates


def test_config_is_validated_with_the_field_named():
    with pytest.raises(ConfigError, match="mu"):
        SceneConfig(mu=-1)
    with pytest.raises(ConfigError, match="controller"):
        ShakeConfig.of(controller="psychic")
    with pytest.raises(ConfigError, match="finger"):
        HandConfig(finger="tentacle")
    with pytest.raises(ConfigError, match="grip_force_n"):
        HandConfig(grip_force_n=0.0)
    with pytest.raises(ConfigError, match="profile"):
        ShakeConfig.of(profile="wobble")
    with pytest.raises(ConfigError, match="mode"):
        ShakeConfig.of(profile="ramp", mode="bisect")
    with pytest.raises(ConfigError, match="directions"):
        ShakeConfig.of(directions="sideways")
    with pytest.raises(ConfigError, match="random:K"):
        ShakeConfig.of(directions="random:0")
    with pytest.raises(ConfigError, match="mode"):
        ShakeConfig.of(mode="wiggle")
    with pytest.raises(ConfigError, match="magnitudes"):
        ShakeConfig.of(magnitudes=())
    with pytest.raises(ConfigError, match="squeeze_depth_m"):
        SceneConfig(hand=HandConfig(squeeze_depth_m=1e-5))  # kp = 1e6 N/m: omega dt > 1.5
    with pytest.raises(ConfigError, match="squeeze_depth_m"):  # fine at 10 N, not at 1 kN
        SceneConfig(hand=HandConfig(grip_force_n=1000.0))
    with pytest.raises(ConfigError, match="squeeze_depth_m"):  # fine at 2 ms, not at 5 ms
        SceneConfig(timestep_s=0.005, contact_timeconst_s=0.01, weld_timeconst_s=0.01)
    with pytest.raises(ConfigError, match="hand"):
        SceneConfig(hand=ShakeConfig())
    with pytest.raises(ConfigError, match="contact_timeconst_s"):
        SceneConfig(contact_timeconst_s=0.001)  # < 2 timesteps
    with pytest.raises(ConfigError, match="cone"):
        SceneConfig(cone="round")
    with pytest.raises(ConfigError, match="scene"):
        shake_grasps(load_object("box"), _one(BOX_P, BOX_N), ShakeConfig(), ShakeConfig())
    # No field belongs to two configs (they share the [simulation] TOML section).
    from dataclasses import fields
    names = [{f.name for f in fields(c)} for c in (SceneConfig, HandConfig, ShakeConfig)]
    assert not (names[0] & names[1]) | (names[0] & names[2]) | (names[1] & names[2])


def test_sim_density_scales_the_mass(box):
    sim, _ = settle_grasp(box, BOX_P, BOX_N, SceneConfig(density=1000.0), ShakeConfig())
    # (1e-8: the scene frame's 2**-32 m grid changes the mass by ~3e-9, harness.sim.frame)
    assert_arrays_close(sim.m.body_mass[sim.body], 2 * box.mass, rtol=1e-8)


def test_cli_shake(tmp_path, box):
    from harness.cli import main
    gs = GraspSet(np.full((2, 4), -1), np.stack([BOX_P, AXIS_P]), np.stack([BOX_N, BOX_N]),
                  object="box")
    write_grasps(gs, tmp_path / "g.csv")
    assert read_grasps(tmp_path / "g.csv").points.shape == (2, 4, 3)
    out = tmp_path / "t.csv"
    assert main(["shake", "--object", "box", "--grasps", str(tmp_path / "g.csv"),
                 "--out", str(out), "--magnitudes", "0.25", "--mu", "0.5"]) == 0
    df = pd.read_csv(out)
    # The CLI runs the pipeline's shake stage: TRIAL_COLUMNS plus the simulated mu.
    assert list(df.columns) == TRIAL_COLUMNS[:1] + ["mu_sim"] + TRIAL_COLUMNS[1:]
    assert len(df) == 2 * 13 and (df.mu_sim == 0.5).all()
    assert df[df.grasp_id == 0].held.all()
    assert main(["shake", "--object", "box", "--grasps", str(tmp_path / "g.csv"),
                 "--out", str(out), "--directions", "nope"]) == 2


def test_cli_shake_limit_takes_the_first_grasps(tmp_path, box):
    from harness.cli import main
    gs = GraspSet(np.full((3, 4), -1), np.stack([BOX_P, AXIS_P, BOX_P]),
                  np.stack([BOX_N, BOX_N, BOX_N]), object="box", grasp_ids=np.array([5, 9, 2]))
    write_grasps(gs, tmp_path / "g.csv")
    out = tmp_path / "t.csv"
    assert main(["shake", "--object", "box", "--grasps", str(tmp_path / "g.csv"),
                 "--out", str(out), "--magnitudes", "0.25", "--limit", "2",
                 "--controller", "equal", "--finger", "force", "--profile", "shake"]) == 0
    df = pd.read_csv(out)
    assert list(df.grasp_id.unique()) == [5, 9] and len(df) == 2 * 13
    assert (df.controller == "equal").all() and (df.finger == "force").all()
    assert (df.profile == "shake").all()
    assert main(["shake", "--object", "box", "--grasps", str(tmp_path / "g.csv"),
                 "--out", str(out), "--limit", "0"]) == 2


def test_capacity_columns_follow_the_config(box):
    """Capacities left out of ShakeConfig.capacities are NaN; the others are finite and
    the circular cone's capacity is at least the inscribed polygon's."""
    gs = _one(BOX_P, BOX_N)
    every = _disturbed(_shake(box, gs, magnitudes=(0.1,)))
    some = _disturbed(_shake(box, gs, magnitudes=(0.1,), capacities=("l1", "linf")))
    for c in ("capacity_l1", "capacity_linf"):
        assert_arrays_close(some[c], every[c], rtol=0)
    assert some["capacity_l1_circ"].isna().all() and some["capacity_linf_circ"].isna().all()
    assert_finite(every[["capacity_l1_circ", "capacity_linf_circ"]].to_numpy())
    # circular >= inscribed polygon, up to the circular value's certified bracket
    # (capacity.IPM_RTOL relative, x 4 grip units)
    from harness.analytic.capacity import IPM_RTOL
    lin = every["capacity_l1"]
    assert (every["capacity_l1_circ"] >= lin - 4e-10 - IPM_RTOL * lin).all()
    with pytest.raises(ConfigError, match="capacities"):
        ShakeConfig.of(capacities=("l2",))


def test_random_directions_are_bounded():
    ShakeConfig.of(directions="random:1000")
    with pytest.raises(ConfigError, match=r"random:K .* \[1, 1000\]"):
        ShakeConfig.of(directions="random:10000000")


def test_a_grasp_thrown_out_is_dropped_wherever_the_mesh_origin_lies(box):
    """A planned box grasp and the same grasp on a copy whose mesh origin lies 1.5 m from
    its centre of mass: the disturbances that throw the box out are 'dropped' on both (the
    speed limits of a blow-up are for a state that has not left the grasp; before, the
    far-origin copy read 2 of these 12 ejections as 'unstable'), and what held on one held
    on the other."""
    from harness.geometry.loading import mesh_from_arrays
    from harness.planners import PlanConfig, plan_grasps
    cfg = PlanConfig(strategy="uniform", samples=200, max_iterations=4, max_grasps=6,
                     time_limit_s=60.0)
    gs = plan_grasps(box, box.surface_samples(200, "even", 0), cfg, np.random.default_rng(0))
    shift = np.array([1.5, 0.0, 0.0])
    moved = mesh_from_arrays("box", box.vertices + shift, box.faces)
    kw = dict(magnitudes=(1.0,), control_trial=False)
    a = _shake(box, _one(gs.points[0], gs.normals[0]), **kw)
    b = _shake(moved, _one(gs.points[0] + shift, gs.normals[0]), **kw)
    assert (a.status == "dropped").sum() >= 2  # some disturbances throw the box out
    assert (a.status != "unstable").all() and (b.status != "unstable").all()
    assert (a.held.to_numpy() == b.held.to_numpy()).all()


def test_thin_internal_force_set_gets_the_fallback_grip_and_settles(box):
    """A grasp FC at mu but not at friction_use * mu has no balanced grip with the 10 %
    margin: the fallback (99 %) gives it one, in equilibrium and inside the cones, and it
    then settles, where the unbalanced equal squeeze pushed it out of the hand."""
    from harness.analytic import metrics
    from harness.sim.controllers import model_grip
    mu, grip = 0.5, 10.0
    ss = box.surface_samples(300, seed=0)
    idx = np.random.default_rng(5).integers(0, len(ss), (4000, 4))
    p, n = ss.points[idx], ss.normals[idx]
    # FC with 8 inscribed edges at 0.97 mu (so inside the LP's 16 edges at 0.99 mu) and
    # not FC even with circular cones at 0.9 mu (so no grip exists with the margin)
    wide = metrics.score_grasps(p, n, box.center_mass, box.rho,
                                metrics.ScoreConfig(mu=0.97 * mu, metrics=("l1",)))
    tight = metrics.score_grasps(p, n, box.center_mass, box.rho,
                                 metrics.ScoreConfig(mu=0.9 * mu, metrics=("l1", "exact")))
    thin = np.flatnonzero(wide.force_closure & ~tight.fc_exact)
    on, off = ControllerConfig(), ControllerConfig(friction_use_fallback=0.0)
    found = []
    for g in thin:
        f, ok = model_grip(p[g], n[g], box.center_mass, box.rho, mu, grip, on)
        if not ok:
            continue  # the normal-force bounds rule it out too
        assert not model_grip(p[g], n[g], box.center_mass, box.rho, mu, grip, off)[1]
        r = p[g] - box.center_mass
        assert_arrays_close(f.sum(0), np.zeros(3), atol=1e-8)
        assert_arrays_close(np.cross(r, f).sum(0), np.zeros(3), atol=1e-8)
        normal = -np.sum(f * n[g], axis=1)
        tang = np.linalg.norm(f + normal[:, None] * n[g], axis=1)
        assert np.all(tang <= 0.99 * mu * normal + 1e-9)
        found.append(g)
        if len(found) == 2:
            break
    assert len(found) == 2, f"only {len(found)} thin grasps among {len(thin)} candidates"
    gs = GraspSet(idx[found], p[found], n[found], object="box")
    with_fb = _shake(box, gs, magnitudes=(0.05,), window_s=0.1)
    without = _shake(box, gs, magnitudes=(0.05,), window_s=0.1, friction_use_fallback=0.0)
    ctl = with_fb[with_fb.control]
    assert ctl["grip_balanced"].all() and ctl["settled"].all()
    assert not without[without.control]["grip_balanced"].any()
    assert not without[without.control]["settled"].all()
