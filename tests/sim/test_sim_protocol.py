"""Protocol v2 (issue 9) in real MuJoCo: grip controllers, finger models, profiles, gravity,
settle as its own outcome, geometry agreement."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from harness.core.grasps import GraspSet
from harness.core.testing import assert_arrays_close
from harness.geometry.collision import part_planes
from harness.geometry.decomposition import decompose
from harness.geometry.loading import load_object
from harness.geometry.objects import SurfaceSamples
from harness.geometry.primitives import BUILTINS
from harness.planners import PlanConfig, plan_grasps
from harness.sim.contact_geometry import project_to_parts
from harness.sim.hand import HandConfig
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig, object_parts
from harness.sim.shake import shake_grasps

BOX_P = np.array([[0.05, 0.015, 0.01], [0.05, -0.015, -0.01],
                  [-0.05, 0.015, -0.01], [-0.05, -0.015, 0.01]])
BOX_N = np.array([[1.0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]])


def _score(points, normals, obj, mu=0.5):
    from harness.analytic import metrics
    return metrics.score_grasps(points, normals, obj.center_mass, obj.rho,
                                metrics.ScoreConfig(mu=mu))


def _one(p, n, name="box") -> GraspSet:
    return GraspSet(np.full((1, 4), -1), np.asarray(p)[None], np.asarray(n)[None], object=name)


def _fc_grasps(obj, count, eps_min=0.02, seed=1, collision_surface=False):
    """Random FC grasps with eps_L1 >= eps_min from the object's surface samples
    (``collision_surface``: the samples projected onto the CoACD parts' surface)."""
    ss = obj.surface_samples(400, seed=0)
    if collision_surface:
        q, n = project_to_parts(ss.points, part_planes(object_parts(obj, decompose(obj))))
        ss = SurfaceSamples(q, n)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(ss), (300 * count, 4))
    # Scored in chunks, stopping once enough are found (the same first ``count`` rows).
    rows = np.zeros(0, dtype=int)
    for start in range(0, len(idx), 50):
        part = idx[start:start + 50]
        sc = _score(ss.points[part], ss.normals[part], obj)
        ok = np.flatnonzero(sc.force_closure & (sc.eps_l1 >= eps_min)) + start
        rows = np.r_[rows, ok][:count]
        if len(rows) == count:
            break
    assert len(rows) == count
    return GraspSet(idx[rows], ss.points[idx[rows]], ss.normals[idx[rows]], object=obj.name)


@pytest.fixture(scope="module")
def box():
    return load_object("box")


def test_noisy_with_zero_sigmas_is_the_oracle_bitwise(box):
    gs = _fc_grasps(box, 2)
    kw = dict(magnitudes=(0.5,), directions="axes+random:2", seed=3)
    oracle = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(controller="oracle", **kw))
    zero = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(
        controller="noisy", noise_position_m=0.0, noise_normal_deg=0.0, noise_mu=0.0,
        noise_com_m=0.0, **kw))
    assert (zero.controller == "noisy").all()
    pd.testing.assert_frame_equal(oracle.drop(columns="controller"),
                                  zero.drop(columns="controller"), check_exact=True)
    # ... and the default σ's change the commanded grip (the settle record differs).
    noisy = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(controller="noisy", **kw))
    assert not np.array_equal(noisy.grip_force_min_n.to_numpy(),
                              oracle.grip_force_min_n.to_numpy())


@pytest.mark.parametrize("controller", ["equal", "measured"])
def test_simple_controllers_hold_the_antipodal_box_grasp(box, controller):
    df = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(),
                      ShakeConfig.of(controller=controller, magnitudes=(0.1, 0.25)))
    assert df.settled.all() and df.held.all(), df[~df.held][["direction", "status"]]
    # equal: every tip presses the grip force (within 10 %).
    assert_arrays_close(df.grip_force_min_n.iloc[0], 10.0, rtol=0.1)
    assert_arrays_close(df.grip_force_max_n.iloc[0], 10.0, rtol=0.1)


def test_ramp_breaks_at_or_above_the_instantaneous_step_bracket(box):
    """Modelling statement (docs/protocol.md, "Ramp vs instantaneous steps"): one grasp x
    12 directions, the ramp (0.5 grip/s) against bisection of INSTANTANEOUS steps (6
    halvings). A step is a shock load (it rings and starts a slip that overshoots), so
    the ramp never breaks below the largest held step, and breaks above the bracket:
    measured ramp / bracket midpoint 1.043 to 1.163, median 1.075. (Against steps rising
    at the ramp's rate they agree within 5 %: tests/sim/test_sim_ramp.py.)"""
    gs = _fc_grasps(box, 1, eps_min=0.05)
    ramp = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(profile="ramp", control_trial=False))
    bis = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(mode="bisect", bisect_iters=6,
                                                           control_trial=False))
    assert ramp.settled.all() and len(ramp) == 12 == len(bis)
    brk_r = ramp.break_magnitude.to_numpy()
    lo = bis.magnitude.to_numpy()
    hi = bis.break_magnitude.to_numpy()
    # every direction breaks in range both ways (a NaN would pass the comparisons below)
    assert np.all(np.isfinite(brk_r)) and np.all(np.isfinite(hi)) and np.all(lo > 0)
    table = pd.DataFrame({"dir": bis.direction, "lo": lo, "hi": hi, "ramp": brk_r})
    assert (brk_r >= lo).all(), table
    ratio = brk_r / (0.5 * (lo + hi))
    assert 1.0 < np.median(ratio) < 1.25 and ratio.min() > 0.95, table


def _force_vs_compliant(box):
    kw = dict(magnitudes=(1.0,), control_trial=False)
    comp = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(), ShakeConfig.of(**kw))
    force = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(hand=HandConfig(finger="force")),
                         ShakeConfig.of(**kw))
    return comp, force


def test_force_finger_holds_where_it_held_and_stays_below_its_limit(box):
    """Stiff, force-limited fingers: a push along the grasp axis moves the box far less
    than with compliant fingers; in every trial that held no tip force exceeds the
    per-finger limit, and in every trial no tip reaches the jam threshold."""
    comp, force = _force_vs_compliant(box)
    c, f = comp.set_index("direction"), force.set_index("direction")
    assert f.loc["+fx", "held"] and c.loc["+fx", "held"]
    assert f.loc["+fx", "translation_m"] < 0.25 * c.loc["+fx", "translation_m"]
    limit = HandConfig().force_limit_n
    assert force.held.sum() >= 10
    assert (force.max_tip_force_n[force.held] <= limit * 1.05).all()
    assert (force.max_tip_force_n < ShakeConfig().tolerances.jam_force_ratio * limit).all()
    assert (force.status != "jammed").all()


def test_force_finger_servo_stays_within_its_limit_and_exceeds_it_only_once_lost(
        box, monkeypatch):
    """Modelling statement (docs/protocol.md, "Force finger over its limit on impact"):
    the antipodal box grasp with force fingers, 12 axes at 1 x grip. At every check the
    servo (actuator) force of every joint is within the force limit; a tip's contact
    force exceeds the limit only at checks where the object is already lost (past a
    pose tolerance: measured +-tx, rotated 101 deg, contact 34.3 N while the servo
    pushes 11.8 N along the normal, the rest from the tip's damping and inertia as the spinning box
    strikes it), and only in trials that end dropped."""
    from harness.sim.trial import GraspSim
    limit = HandConfig().force_limit_n
    checks = []
    observe = GraspSim._observe

    def recorded(self, watch, full, profile, done):
        out = observe(self, watch, full, profile, done)
        if full:
            act = np.abs(self.d.actuator_force[self.info.finger_actuators.ravel()])
            lost = watch.max_t >= watch.tol_t or watch.max_r >= watch.tol_r
            checks.append((float(np.max(self.finger_normal_forces())), float(act.max()),
                           lost))
        return out

    monkeypatch.setattr(GraspSim, "_observe", recorded)
    force = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(hand=HandConfig(finger="force")),
                         ShakeConfig.of(magnitudes=(1.0,), control_trial=False))
    rec = np.array(checks)
    assert len(rec) >= 12 and np.all(np.isfinite(rec))
    assert rec[:, 1].max() <= limit * (1 + 1e-9)
    over = rec[:, 0] > limit
    assert over.any()  # the case this statement is about occurs
    assert rec[over, 2].all()
    assert (force.status[force.max_tip_force_n > limit] == "dropped").all()
    assert (force.max_tip_force_n[force.held] <= limit).all()


def test_gravity_preset_applies_the_weight_in_six_directions(box):
    df = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(),
                      ShakeConfig.of(directions="gravity", control_trial=False))
    assert list(df.direction) == ["+gx", "-gx", "+gy", "-gy", "+gz", "-gz"]
    w = np.linalg.norm(df[["fx", "fy", "fz"]].to_numpy(), axis=1)
    # (the scene frame's mass: its 2**-32 m grid changes it by ~3e-9, harness.sim.frame)
    assert_arrays_close(w, np.full(6, box.mass * 9.81), rtol=1e-8)
    assert df.held.all()


@pytest.mark.slow
@pytest.mark.parametrize("gravity", [False, True])
def test_fc_grasps_settle_on_every_builtin(gravity):
    """FC grasps with eps_L1 >= 0.02 settle (oracle grip) in >= 95 % of cases on every
    built-in, the cup included (3 per object: affordable; 95 % over all of them and no
    object below 2 of 3). Random grasps from samples on the collision surface (on the
    mesh, 2 of 3 torus grasps are geometry_mismatch: 17.6 deg facet angle; docs)."""
    settled = []
    for name in BUILTINS:
        obj = load_object(name)
        gs = _fc_grasps(obj, 3, collision_surface=True)
        df = shake_grasps(obj, gs, SceneConfig(gravity=gravity),
                          ShakeConfig.of(directions="gravity", control_trial=False))
        per = df.groupby("grasp_id").settled.first()
        assert per.sum() >= 2, (name, df.groupby("grasp_id").status.first().to_dict())
        settled += list(per)
    assert np.mean(settled) >= 0.95, np.mean(settled)


# A small deterministic planner budget (iterations, not wall time) on the even sampler.
PLAN = PlanConfig(strategy="uniform", samples=300, sample_method="even", max_iterations=16,
                  max_grasps=8, enumerate_limit=2000, time_limit_s=600.0)


def _planned_fc(obj, count: int, eps_min: float = 0.02) -> GraspSet:
    """Planner grasps with eps_L1 >= eps_min (the first ``count``, in the planner's order)."""
    ss = obj.surface_samples(PLAN.samples, PLAN.sample_method, 0)
    gs = plan_grasps(obj, ss, PLAN, np.random.default_rng(0))
    assert gs.stats["stopped_by"] != "time_limit"
    sc = _score(gs.points, gs.normals, obj)
    keep = np.flatnonzero(sc.force_closure & (sc.eps_l1 >= eps_min))[:count]
    assert len(keep) == count, (obj.name, len(gs), sc.eps_l1)
    return GraspSet(gs.indices[keep], gs.points[keep], gs.normals[keep], object=obj.name,
                    grasp_ids=gs.grasp_ids[keep])


@pytest.mark.slow
@pytest.mark.parametrize("gravity", [False, True])
def test_planned_fc_grasps_settle_on_every_builtin(gravity):
    """Issue 9: planner FC grasps with eps_L1 >= 0.02 settle under oracle in >= 95 % of
    cases on every built-in, the cup included, gravity off and on (6 per object; the
    geometry check runs too: a geometry_mismatch counts as not settled)."""
    settled, statuses = [], {}
    for name in BUILTINS:
        obj = load_object(name)
        gs = _planned_fc(obj, 6)
        df = shake_grasps(obj, gs, SceneConfig(gravity=gravity),
                          ShakeConfig.of(directions="gravity", window_s=0.05, control_trial=False),
                          decompose(obj))
        per = df.groupby("grasp_id").settled.first()
        statuses[name] = df.groupby("grasp_id").status.first().value_counts().to_dict()
        assert per.sum() >= 5, (name, statuses[name])
        settled += list(per)
    assert len(settled) == 6 * len(BUILTINS)
    assert np.mean(settled) >= 0.95, (np.mean(settled), statuses)


def test_grip_carries_a_known_load_inside_the_cones(box):
    """grip_forces(external=w): the contact forces balance w (force and torque about the
    com) with the mean normal still the grip, every force inside its friction cone."""
    from harness.analytic.grip import contact_frames, grip_forces
    weight = np.array([0.0, 0.0, -9.81 * box.mass, 0.0, 0.0, 0.0])
    f, ok = grip_forces(BOX_P, BOX_N, box.center_mass, box.rho, 10.0, 0.5, external=weight)
    assert ok
    world = np.einsum("ik,ikc->ic", f, contact_frames(BOX_N))
    r = BOX_P - box.center_mass
    assert_arrays_close(world.sum(0), -weight[:3], atol=1e-9)
    assert_arrays_close(np.cross(r, world).sum(0), np.zeros(3), atol=1e-9)
    assert_arrays_close(f[:, 0].mean(), 10.0, rtol=1e-9)
    assert np.all(np.linalg.norm(f[:, 1:], axis=1) <= 0.9 * 0.5 * f[:, 0] + 1e-9)
    # Without the load the same grasp's grip is internal (sums to zero).
    f0, _ = grip_forces(BOX_P, BOX_N, box.center_mass, box.rho, 10.0, 0.5)
    assert_arrays_close(np.einsum("ik,ikc->ic", f0, contact_frames(BOX_N)).sum(0),
                        np.zeros(3), atol=1e-9)


def test_gravity_on_the_box_grasp_settles_without_sag(box):
    """The hold carries the weight and the oracle grip carries it after release: the
    settled box moves < 0.1 mm under gravity (v2 before the fix: ~1-2 mm)."""
    df = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(gravity=True),
                      ShakeConfig.of(directions="gravity", window_s=0.05, control_trial=False))
    assert df.settled.all()
    assert (df.settle_translation_m < 1e-4).all(), df.settle_translation_m.iloc[0]


def test_project_to_parts_lands_on_the_box_faces(box):
    """One convex part (the box): a point 3 mm inside the +x face and one 2 mm outside the
    -y face move onto those faces with their outward normals."""
    planes = part_planes(object_parts(box, decompose(box)))
    p = np.array([[0.047, 0.01, 0.0], [0.0, -0.032, 0.005]])
    q, n = project_to_parts(p, planes)
    assert_arrays_close(q, [[0.05, 0.01, 0.0], [0.0, -0.03, 0.005]], atol=1e-9)
    assert_arrays_close(n, [[1.0, 0, 0], [0, -1.0, 0]], atol=1e-9)


def test_step_rise_rate_is_validated_and_lengthens_the_trial(box):
    from harness.core.errors import ConfigError
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="step_rise_rate"):
            ShakeConfig.of(step_rise_rate=bad)
    assert ShakeConfig().disturbance.step_rise_rate == float("inf")
    kw = dict(magnitudes=(0.5,), directions="axes", control_trial=False, window_s=0.2,
              early_exit=False)
    inst = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(), ShakeConfig.of(**kw))
    rise = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(),
                        ShakeConfig.of(step_rise_rate=1.0, **kw))
    # Held trials run the whole window, plus 1.5 * m / rate = 0.75 s of rise (375 steps).
    held = inst.held.to_numpy() & rise.held.to_numpy()
    assert held.sum() >= 10
    assert (inst.sim_steps[held] == 100).all() and (rise.sim_steps[held] == 475).all()


def test_early_exit_decides_every_box_trial_as_the_full_window_does(box):
    """Step trials stop once their outcome is decided (ShakeConfig.early_exit): on two FC
    box grasps x 12 axes x magnitudes from held to dropped, the early-exit table has the
    same held / status in every row as the full-window one, in far fewer steps; the
    zero-disturbance control (creep) always runs its whole window."""
    from harness.core.errors import ConfigError
    for bad in (dict(early_exit=1), dict(early_exit_safety=0.5), dict(early_exit_min_s=-1.0)):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            ShakeConfig.of(**bad)
    gs = _fc_grasps(box, 2)
    kw = dict(magnitudes=(0.1, 0.5, 1.0, 2.0), capacities=())
    full = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(early_exit=False, **kw))
    fast = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(**kw))
    assert full.settled.all()
    assert {"held", "moved", "dropped"} <= set(full.status)
    assert (full.status == fast.status).all() and (full.held == fast.held).all()
    assert (fast.sim_steps <= full.sim_steps).all()
    assert fast.sim_steps.sum() < 0.5 * full.sim_steps.sum()
    ctrl = fast[fast.control]
    assert (ctrl.sim_steps == round(ShakeConfig().trial.window_s / SceneConfig().timestep_s)).all()
    # A held trial's reported maxima come from its shorter window, so they can only be
    # smaller, and here they are within the tolerances by far.
    held = full.held.to_numpy()
    assert (fast.rotation_deg[held] <= full.rotation_deg[held] + 1e-12).all()
    assert np.all(np.isfinite(fast.rotation_deg.to_numpy()))
