"""A grasp with an articulated hand posed at it, written as a self-contained MuJoCo scene
(`harness scene --hand NAME`): scene.xml, the hand's meshes and one STL per convex part.

The scene is the reach model's (harness.sim.hands.model), in the scene frame (origin at
the object's centre of mass): the object a static body of its convex parts, the hand's
mount body fixed at the solved wrist pose (no free joint: the wrist is held), its finger
joints at the solution in the keyframe ``grasp`` (qpos, and ctrl for the hand's position
actuators), gravity off. ``python -m mujoco.viewer --mjcf DIR/scene.xml`` opens it; load
the keyframe to close the fingers (the model's own qpos0 has them straight).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from harness.core.errors import OutputError
from harness.sim.hands.model import OBJECT_BODY, hand_spec

KEY = "grasp"


def _copy_meshes(spec, hand, out: Path) -> None:
    """Copy the hand's mesh files next to scene.xml, named by their mesh (relative)."""
    src_dir = Path(hand.mjcf).resolve().parent / (spec.meshdir or "")
    for mesh in spec.meshes:
        if not mesh.file:
            continue
        src = Path(mesh.file) if Path(mesh.file).is_absolute() else src_dir / mesh.file
        name = f"hand_{mesh.name or src.stem}{src.suffix}"
        shutil.copyfile(src, out / name)
        mesh.file = name


def export_hand_scene(hand, parts, wrist_pos, wrist_quat, joints, out_dir,
                      name: str = "grasp") -> Path:
    """Write ``out_dir/scene.xml`` (and its meshes): ``hand`` with its mount at
    (``wrist_pos``, ``wrist_quat``: m, w x y z) and its finger joints at ``joints`` (the
    Hand.joints order, rad) beside the convex ``parts`` (scene frame). Returns the path."""
    import mujoco
    import trimesh
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out}: is a file; --out names a folder for scene.xml")
    out.mkdir(parents=True, exist_ok=True)
    spec = hand_spec(hand, free_wrist=False)
    spec.modelname = name
    mount = spec.body(hand.mount_body)
    mount.pos = [float(x) for x in wrist_pos]
    mount.quat = [float(x) for x in wrist_quat]
    _copy_meshes(spec, hand, out)
    body = spec.worldbody.add_body(name=OBJECT_BODY)
    for k, (v, f) in enumerate(parts):
        fname = f"part{k}.stl"
        trimesh.Trimesh(np.asarray(v), np.asarray(f), process=False).export(out / fname)
        mesh = spec.add_mesh(name=f"harness_part{k}", file=fname)
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        g = body.add_geom(name=f"harness_part{k}", type=mujoco.mjtGeom.mjGEOM_MESH,
                          meshname=f"harness_part{k}")
        g.rgba = [0.75, 0.6, 0.4, 0.8]
    spec.meshdir = str(out.resolve())  # for compiling here; the file says "." (relative)
    model = spec.compile()
    qpos = model.qpos0.copy()
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in hand.joints]
    qpos[model.jnt_qposadr[ids]] = np.asarray(joints, float)
    ctrl = np.zeros(model.nu)
    for a in range(model.nu):
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
            ctrl[a] = qpos[model.jnt_qposadr[model.actuator_trnid[a, 0]]]
    key = spec.add_key(name=KEY)
    key.qpos = qpos.tolist()
    key.ctrl = ctrl.tolist()
    xml = spec.to_xml().replace(f'meshdir="{spec.meshdir}"', 'meshdir="."')
    path = out / "scene.xml"
    tmp = out / ".scene.xml.tmp"
    tmp.write_text(xml, encoding="utf-8")
    tmp.replace(path)
    mujoco.MjModel.from_xml_path(str(path))  # what was written compiles from disk
    return path
