"""The MuJoCo scene: mass properties, convex parts, fingertip placement, collision filter,
and the exported scene.xml (real MuJoCo and CoACD, no mocks)."""

from __future__ import annotations

import numpy as np
import pytest

from harness.analytic.grip import contact_frames
from harness.core.errors import MeshWarning, SimulationError
from harness.core.grasps import GraspSet, write_grasps
from harness.core.testing import assert_arrays_close
from harness.geometry.decomposition import decompose
from harness.geometry.loading import load_object
from harness.sim.frame import scene_frame
from harness.sim.hand import HandConfig
from harness.sim.scene import SceneConfig, build_scene, export_scene

# Two opposing pairs on the box's +-x faces (box: 10 x 6 x 4 cm, centred at its com).
BOX_P = np.array([[0.05, 0.015, 0.01], [0.05, -0.015, -0.01],
                  [-0.05, 0.015, -0.01], [-0.05, -0.015, 0.01]])
BOX_N = np.array([[1.0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]])


def _l_shape_grasp(obj):
    """Four samples of the L-bracket (any four: the tests here do not simulate)."""
    ss = obj.surface_samples(200, seed=0)
    rows = np.array([0, 50, 100, 150])
    return ss.points[rows], ss.normals[rows]


@pytest.mark.parametrize("name", ["box", "l_shape"])
def test_mass_inertia_and_com_equal_trimesh(name):
    import mujoco

    from harness.geometry.decomposition import decompose
    obj = load_object(name)
    p, n = _l_shape_grasp(obj)
    dec = decompose(obj)
    model, info = build_scene(obj, p, n, SceneConfig(), decomposition=dec)
    b = info.object_body
    # MuJoCo's mass equals trimesh's (issue 4: within 1 %; here exact, set explicitly).
    assert_arrays_close(model.body_mass[b], obj.mass, rtol=1e-9)
    # Inertia: the principal moments and the com (world = object frame at t = 0).
    assert_arrays_close(np.sort(model.body_inertia[b]), np.sort(np.linalg.eigvalsh(obj.inertia)),
                        rtol=1e-6, atol=1e-12)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert_arrays_close(data.xipos[b], obj.center_mass, rtol=0, atol=1e-9)
    # Full tensor back in world axes.
    rot = data.ximat[b].reshape(3, 3)
    assert_arrays_close(rot @ np.diag(model.body_inertia[b]) @ rot.T, obj.inertia,
                        rtol=1e-6, atol=1e-12)
    assert info.n_parts == dec.n_parts


@pytest.mark.parametrize("name", ["l_shape", "cup"])
def test_every_collision_part_is_convex(name):
    import mujoco
    import trimesh
    obj = load_object(name)
    p, n = _l_shape_grasp(obj)
    model, info = build_scene(obj, p, n, SceneConfig())
    assert info.n_parts >= 2, "a concave object needs several parts"
    for g in info.object_geoms:
        mid = model.geom_dataid[g]
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
        v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        verts = model.mesh_vert[v0:v0 + nv]
        faces = model.mesh_face[f0:f0 + nf]
        part = trimesh.Trimesh(verts, faces, process=True)
        hull = trimesh.convex.convex_hull(verts)
        # Convex: the part is its own hull (same volume, watertight).
        assert part.is_watertight
        assert_arrays_close(part.volume, hull.volume, rtol=1e-6)


def test_fingertips_start_outside_and_collide_only_with_the_object():
    import mujoco
    obj = load_object("box")
    cfg = SceneConfig()
    model, info = build_scene(obj, BOX_P, BOX_N, cfg)
    data = mujoco.MjData(model)
    # Joint zero: the sphere touches the surface at the contact point.
    mujoco.mj_forward(model, data)
    centres = data.xpos[[model.geom_bodyid[g] for g in info.finger_geoms]]
    assert_arrays_close(centres, BOX_P + cfg.hand.fingertip_radius_m * BOX_N, atol=1e-12)
    # At the approach start (approach_gap_m out along the normal) nothing touches.
    from harness.sim.protocol import ShakeConfig
    data.qpos[info.finger_qpos[:, 0]] = -ShakeConfig().trial.approach_gap_m
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    # Collision filter: tip-tip pairs never collide, tip-object pairs do.
    ct, ca = model.geom_contype, model.geom_conaffinity

    def collide(a, b):
        return bool((ct[a] & ca[b]) or (ct[b] & ca[a]))

    tips = info.finger_geoms
    assert not any(collide(a, b) for a in tips for b in tips if a != b)
    assert all(collide(a, b) for a in tips for b in info.object_geoms)
    # Four tips on top of each other, away from the object: no contact at all.
    far = np.tile([0.2, 0.0, 0.0], (4, 1))
    model2, _ = build_scene(obj, far, np.tile([1.0, 0, 0], (4, 1)), cfg)
    data2 = mujoco.MjData(model2)
    mujoco.mj_forward(model2, data2)
    assert data2.ncon == 0


def test_contact_frames_are_right_handed_orthonormal(rng):
    n = rng.standard_normal((4, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    f = contact_frames(n)
    assert_arrays_close(f[:, 0], -n, atol=1e-12)
    for k in range(4):
        assert_arrays_close(f[k] @ f[k].T, np.eye(3), atol=1e-12)
        assert_arrays_close(np.linalg.det(f[k]), 1.0, atol=1e-12)


def test_protocol_options_reach_the_model():
    import mujoco
    cfg = SceneConfig(mu=0.3, timestep_s=0.001, impratio=5.0, noslip_iterations=7)
    model, info = build_scene(load_object("box"), BOX_P, BOX_N, cfg)
    assert model.opt.timestep == 0.001
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.impratio == 5.0
    assert_arrays_close(model.opt.gravity, np.zeros(3), atol=0)
    assert np.all(model.geom_condim == 3)
    assert np.all(model.geom_friction[:, 0] == 0.3)
    assert model.opt.noslip_iterations == 7
    # Gravity is an option (off by default, -z when on).
    grav, _ = build_scene(load_object("box"), BOX_P, BOX_N, SceneConfig(gravity=True))
    assert_arrays_close(grav.opt.gravity, np.array([0.0, 0.0, -9.81]), atol=0)


@pytest.mark.parametrize("grip", [5.0, 20.0])
def test_servo_stiffness_and_limits_scale_with_the_grip(grip):
    """kp and force limits are proportional to the grip (displacements in grip units do not
    depend on it); the force finger is force_finger_stiffness_ratio x stiffer."""
    h = HandConfig()
    obj = load_object("box")
    for finger, ratio in (("compliant", 1.0), ("force", h.force_finger_stiffness_ratio)):
        hand = HandConfig(grip_force_n=grip, finger=finger)
        model, info = build_scene(obj, BOX_P, BOX_N, SceneConfig(hand=hand))
        assert info.finger == finger
        a = info.finger_actuators
        assert_arrays_close(model.actuator_gainprm[a[:, 0], 0],
                            np.full(4, ratio * grip / h.squeeze_depth_m), rtol=1e-12)
        assert_arrays_close(model.actuator_gainprm[a[:, 1:], 0].ravel(),
                            np.full(8, h.tangent_stiffness_ratio * grip / h.squeeze_depth_m),
                            rtol=1e-12)
        assert_arrays_close(model.actuator_forcerange[a.ravel(), 1],
                            np.full(12, h.finger_force_limit_ratio * grip), rtol=1e-12)
        # the hand's own figures are the compiled ones
        assert_arrays_close(model.actuator_gainprm[a[:, 0], 0],
                            np.full(4, hand.kp_normal_n_per_m), rtol=1e-12)
        assert_arrays_close(model.actuator_forcerange[a.ravel(), 1],
                            np.full(12, hand.force_limit_n), rtol=1e-12)


def test_xfrc_applied_acts_at_the_centre_of_mass():
    """A pure force on the free object (fingers far away) makes no rotation, even on the
    L-bracket whose com is off its body origin."""
    import mujoco
    obj = load_object("l_shape")
    p, n = _l_shape_grasp(obj)
    model, info = build_scene(obj, p + 0.05 * n, n, SceneConfig())   # tips 5 cm out: no contact
    data = mujoco.MjData(model)
    data.eq_active[info.weld] = 0
    data.xfrc_applied[info.object_body] = [1.0, -2.0, 0.5, 0, 0, 0]
    mujoco.mj_step(model, data, 50)
    w = data.qvel[info.object_dof[3:]]
    assert np.max(np.abs(w)) < 1e-9
    # and the com accelerates as F / m
    t = 50 * model.opt.timestep
    assert_arrays_close(data.qvel[info.object_dof[:3]], np.array([1.0, -2, 0.5]) * t / obj.mass,
                        rtol=1e-6)


def test_bad_grasp_arrays_are_refused():
    obj = load_object("box")
    with pytest.raises(SimulationError, match=r"\(4, 3\)"):
        build_scene(obj, BOX_P[:3], BOX_N[:3], SceneConfig())
    with pytest.raises(SimulationError, match="unit"):
        build_scene(obj, BOX_P, 2 * BOX_N, SceneConfig())


def test_export_scene_is_self_contained_and_keeps_mass(tmp_path):
    import mujoco
    obj = load_object("l_shape")
    p, n = _l_shape_grasp(obj)
    gs = GraspSet(np.full((1, 4), -1), p[None], n[None], object="l_shape")
    path = export_scene(obj, gs, 0, tmp_path / "scene", SceneConfig())
    files = sorted(x.name for x in path.parent.iterdir())
    assert "scene.xml" in files and any(f.endswith(".stl") for f in files)
    # Move the folder: relative mesh paths still resolve.
    moved = tmp_path / "moved"
    path.parent.rename(moved)
    model = mujoco.MjModel.from_xml_path(str(moved / "scene.xml"))
    built, info = build_scene(obj, p, n, SceneConfig())
    assert model.nbody == built.nbody and model.ngeom == built.ngeom and model.nu == built.nu
    # (rtol 1e-8: the scene frame's 2**-32 m grid moves the mass by ~4e-9)
    assert_arrays_close(model.body_mass, built.body_mass, rtol=1e-8)
    assert_arrays_close(model.body_mass[info.object_body], obj.mass, rtol=1e-8)
    assert model.nkey == 1
    # it is the scene the shake simulates: the scene frame (centre of mass at the origin)
    frame = scene_frame(obj, decompose(obj))
    sim, _ = build_scene(frame.obj, frame.points(p), n, SceneConfig(), frame.decomposition)
    assert_arrays_close(model.body_pos, sim.body_pos, rtol=0, atol=1e-7)  # (XML: 6 digits)
    assert_arrays_close(model.body_ipos[info.object_body], np.zeros(3), atol=1e-9)
    assert np.linalg.norm(obj.center_mass) > 0.01     # (so the frames differ here)
    # at the scene's density, as simulated (the object was loaded at 500 kg/m^3)
    heavy = export_scene(obj, gs, 0, tmp_path / "heavy", SceneConfig(density=1000.0))
    m2 = mujoco.MjModel.from_xml_path(str(heavy))
    assert_arrays_close(m2.body_mass[info.object_body], 2.0 * obj.mass, rtol=1e-8)


def test_export_scene_refusals_write_nothing(tmp_path):
    """A scene MuJoCo cannot compile (a 0.1 mm box: inertia below MuJoCo's floor) and an
    empty grasp file are one-line SimulationErrors, and no file is left behind."""
    with pytest.warns(MeshWarning, match="outside hand-held sizes"):
        tiny = load_object("box", scale=0.001)
    gs = GraspSet(np.full((1, 4), -1), 0.001 * BOX_P[None], BOX_N[None], object="box")
    with pytest.raises(SimulationError, match="could not compile the scene"):
        export_scene(tiny, gs, 0, tmp_path / "tiny", SceneConfig())
    assert not (tmp_path / "tiny").exists()
    empty = GraspSet(np.zeros((0, 4), int), np.zeros((0, 4, 3)), np.zeros((0, 4, 3)),
                     object="box")
    with pytest.raises(SimulationError, match="no grasps"):
        export_scene(load_object("box"), empty, 0, tmp_path / "empty", SceneConfig())
    assert not (tmp_path / "empty").exists()


def test_cli_scene(tmp_path):
    import mujoco

    from harness.cli import main
    gs = GraspSet(np.full((2, 4), -1), np.stack([BOX_P, BOX_P]), np.stack([BOX_N, BOX_N]),
                  object="box")
    write_grasps(gs, tmp_path / "g.csv")
    out = tmp_path / "sc"
    assert main(["scene", "--object", "box", "--grasps", str(tmp_path / "g.csv"),
                 "--index", "1", "--out", str(out)]) == 0
    model = mujoco.MjModel.from_xml_path(str(out / "scene.xml"))
    assert_arrays_close(model.body_mass[1], load_object("box").mass, rtol=1e-8)  # (grid)
    # Out-of-range index: a HarnessError -> exit code 2 with a message.
    assert main(["scene", "--object", "box", "--grasps", str(tmp_path / "g.csv"),
                 "--index", "5", "--out", str(out)]) == 2
