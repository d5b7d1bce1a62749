"""Frame invariance: the shake's outcome does not depend on where the user's frame lies.

The simulation runs in the scene frame (harness.sim.frame: origin at the centre of mass,
coordinates on a 2**-32 m grid), so the same box, parts and grasps given in a translated
frame map to bitwise-identical MuJoCo inputs; rotated, they map to the same physics up to
float rounding. Planned near_cm grasps on the box (whose parts are its hull, moved with the
mesh: CoACD's output depends on its input frame, the claim is for the same parts).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.core.grasps import GraspSet
from harness.geometry.decomposition import decompose
from harness.geometry.loading import load_object
from harness.planners import PlanConfig, plan_grasps
from harness.sim.disturbances import disturbance_directions
from harness.sim.frame import GRID_M, moved_object, quantised, scene_frame
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig
from harness.sim.shake import settle_grasp, shake_grasps

SHIFT = np.array([1.5, -0.8, 0.6])
MEASURED = ("translation_m", "rotation_deg", "max_slip_m", "max_tip_force_n",
            "max_penetration_m", "settle_translation_m", "settle_rotation_deg",
            "grip_force_min_n", "grip_force_max_n", "geometry_distance_m", "capacity_l1")
# Magnitudes at which these grasps both hold and break (drops and slips among the breaks).
MAGS = (0.2, 0.4)


def _rot(axis, deg: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = math.radians(deg)
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k


ROT_Z90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # exact in floats
ROT_GENERIC = _rot((0.3, -0.5, 0.8), 37.0)


@pytest.fixture(scope="module")
def box():
    obj = load_object("box")
    cfg = PlanConfig(strategy="near_cm", samples=300, max_iterations=16, max_grasps=10,
                     enumerate_limit=2000, time_limit_s=600.0)
    gs = plan_grasps(obj, obj.surface_samples(cfg.samples, cfg.sample_method, 0), cfg,
                     np.random.default_rng(0))
    assert len(gs) == 10
    return obj, decompose(obj), gs


def _moved(obj, dec, gs, rot, shift):
    o, d = moved_object(obj, dec, rot, shift)
    g = GraspSet(gs.indices, gs.points @ rot.T + shift, gs.normals @ rot.T, object=gs.object,
                 grasp_ids=gs.grasp_ids)
    return o, d, g


def test_the_scene_frame_is_the_centre_of_mass_frame_on_a_grid(box):
    obj, dec, _ = box
    o2, d2 = moved_object(obj, dec, np.eye(3), SHIFT)
    f1, f2 = scene_frame(obj, dec), scene_frame(o2, d2)
    assert np.allclose(f2.origin - f1.origin, SHIFT, atol=1e-12)
    # Bitwise-identical geometry and mass properties in both frames, on the grid.
    assert np.array_equal(f1.obj.vertices, f2.obj.vertices)
    assert np.array_equal(f1.obj.vertices, quantised(f1.obj.vertices))
    assert np.all(np.abs(f1.obj.vertices - (obj.vertices - obj.center_mass)) <= GRID_M)
    for (v1, _), (v2, _) in zip(f1.decomposition.parts, f2.decomposition.parts, strict=True):
        assert np.array_equal(v1, v2)
    assert f1.obj.mass == f2.obj.mass and f1.obj.rho == f2.obj.rho
    assert np.array_equal(f1.obj.inertia, f2.obj.inertia)
    assert np.array_equal(f1.obj.center_mass, np.zeros(3))
    # ... and the same body as the user's frame, to rounding: mass, inertia about the com.
    assert abs(f1.obj.mass / obj.mass - 1) < 1e-8 and abs(f1.obj.rho / obj.rho - 1) < 1e-8
    assert np.allclose(f1.obj.inertia, obj.inertia, rtol=1e-7, atol=1e-12)


def test_translation_leaves_every_trial_bitwise_equal(box):
    """10 grasps x 12 axes x 2 magnitudes = 240 trials in the user's frame and translated
    by (1.5, -0.8, 0.6) m: the same statuses and held flags, measurements equal."""
    obj, dec, gs = box
    shake = ShakeConfig.of(magnitudes=MAGS, control_trial=False)
    a = shake_grasps(obj, gs, SceneConfig(), shake, dec)
    o2, d2, g2 = _moved(obj, dec, gs, np.eye(3), SHIFT)
    b = shake_grasps(o2, g2, SceneConfig(), shake, d2)
    assert len(a) == 240 and a.settled.all()
    counts = a.status.value_counts()
    # the outcomes include holds, drops and slips (not a test of an all-held table)
    assert counts.get("held", 0) >= 100 and counts.get("dropped", 0) >= 3
    assert counts.get("slipped", 0) >= 1 and (~a.held).sum() >= 10
    assert (a.status == b.status).all() and (a.held == b.held).all()
    for col in MEASURED:
        x, y = a[col].to_numpy(float), b[col].to_numpy(float)
        assert np.array_equal(np.isnan(x), np.isnan(y)), col
        assert np.nanmax(np.abs(x - y)) <= 1e-12 * max(1.0, np.nanmax(np.abs(x))), col


def _rotated_outcomes(obj, dec, gs, rot, count: int):
    """Per grasp x axis x magnitude: (status, held) with the object, its parts, the grasp
    and every disturbance direction (force and torque parts) rotated by ``rot``."""
    shake = ShakeConfig.of(magnitudes=MAGS, control_trial=False)
    dirs, _ = disturbance_directions(shake, 0)
    out = []
    for g in range(count):
        sim, rec = settle_grasp(obj, gs.points[g], gs.normals[g], SceneConfig(), shake, dec,
                                int(gs.grasp_ids[g]))
        assert rec["status"] == "settled"
        for u in dirs:
            u = np.r_[rot @ u[:3], rot @ u[3:]]
            for m in MAGS:
                r = sim.trial(u, m, "step")
                out.append((r["status"], r["held"], r["translation_m"]))
    return out


@pytest.mark.parametrize("rot, exact", [(ROT_Z90, True), (ROT_GENERIC, False)])
def test_rotating_object_grasps_and_directions_together_keeps_the_outcomes(box, rot, exact):
    """8 grasps x 12 axes x 2 magnitudes = 192 trials, the object, grasps and directions
    rotated together: 90 deg about z (exact in floats) and 37 deg about a generic axis.
    The generic rotation is not bitwise the same scene (the rotated vertices, float32
    mesh storage, tangent frames and MuJoCo's mesh frames round differently): its
    measurements differ by ~1e-9 m (median; the largest, 1.8e-4 m, on a trial that moved
    1.8 % of the tolerance), so a trial that close to a threshold could flip; none of
    these does (measured on 240 trials: 0 flips), and every status is asserted equal."""
    obj, dec, gs = box
    ref = _rotated_outcomes(obj, dec, gs, np.eye(3), 8)
    rot_o, rot_d, rot_g = _moved(obj, dec, gs, rot, np.zeros(3))
    got = _rotated_outcomes(rot_o, rot_d, rot_g, rot, 8)
    assert len(ref) == 192
    held = np.array([r[1] for r in ref])
    assert held.sum() >= 100 and (~held).sum() >= 8
    assert [r[0] for r in ref] == [r[0] for r in got]
    t = np.array([(a[2], b[2]) for a, b in zip(ref, got, strict=True) if a[1]])
    assert np.all(np.isfinite(t))
    dt = np.abs(t[:, 0] - t[:, 1])
    tol = ShakeConfig().tolerances.translation_tol_m
    if exact:
        assert dt.max() < 1e-12
    else:
        assert np.median(dt) < 1e-6 and dt.max() < 0.05 * tol
