"""Scene: one object and four fingertips as a MuJoCo model (built with ``mujoco.MjSpec``).

Layout (every value and its reason: docs/protocol.md):

* ``object``: a free body in the frame it is given (world = that frame at t = 0; the shake
  layer gives the scene frame, origin at the centre of mass: harness.sim.frame). Its
  collision geoms are the convex parts of a ``ConvexDecomposition`` (CoACD); its mass,
  centre of mass and inertia are set explicitly from the ``ObjectModel`` (trimesh's volume
  integrals at the object's density), so MuJoCo's mass equals trimesh's exactly and the
  parts' hull volumes (slightly larger than the mesh for concave objects) do not leak in.
* ``finger0..3``: sphere bodies on three slide joints each, expressed in the contact frame
  ``(n_in, t1, t2)`` of the contact (``harness.analytic.friction.tangent_frames``). Joint zero puts
  the sphere tangent to the surface at the contact point. Each joint is driven by a
  force-limited position servo (``kp``, ``forcerange``) with joint damping (integrated
  implicitly by ``implicitfast``); gains, limits and the two finger models are the hand's
  (``harness.sim.hand.HandConfig``, ``SceneConfig.hand``). In both finger models the
  tangential servos hold the fingertip at the contact point (friction does the rest).
* ``hold``: a weld of the object to the world, active while the fingers approach and
  squeeze, released before the settle phase (so "held" cannot come from the squeeze
  throwing the object somewhere stable: the settle displacement is measured).

Fingertips collide only with the object (``contype``/``conaffinity`` bits), never with
each other; gravity is off unless ``SceneConfig.gravity``: the disturbance is the only load,
as in DexGraspBench (docs/protocol.md). This module knows nothing of the protocol
(harness.sim.shake).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.analytic.grip import contact_frames
from harness.analytic.soft_finger import DEFAULT_TORSION_M
from harness.core import defaults
from harness.core.errors import ConfigError, SimulationError
from harness.core.params import check, param
from harness.sim.hand import HandConfig

N_FINGERS = 4
OBJECT_BODY = "object"
WELD_NAME = "hold"
# Collision bits: fingertips (type 1) touch the object (affinity 1) and nothing else.
_FINGER_CONTYPE, _FINGER_CONAFFINITY = 1, 2
_OBJECT_CONTYPE, _OBJECT_CONAFFINITY = 2, 1
_CONES = {"elliptic": "mjCONE_ELLIPTIC", "pyramidal": "mjCONE_PYRAMIDAL"}
_INTEGRATORS = {"implicitfast": "mjINT_IMPLICITFAST", "implicit": "mjINT_IMPLICIT",
                "euler": "mjINT_EULER", "rk4": "mjINT_RK4"}
_OBJECT_RGBA = (0.75, 0.6, 0.4, 1.0)
_FINGER_RGBA = ((0.85, 0.2, 0.2, 1.0), (0.2, 0.7, 0.2, 1.0), (0.2, 0.3, 0.85, 1.0),
                (0.85, 0.75, 0.1, 1.0))
_AXES = ("n", "t1", "t2")
# contact model -> the MuJoCo condims it may use: "point" = Coulomb friction at a point
# (condim 3; 1 = frictionless), "soft" = Coulomb plus torsional friction about the normal
# (condim 4, harness.analytic.soft_finger's model); condim 6 adds rolling friction, which
# neither model has, so it is refused rather than silently given a rolling coefficient
CONTACT_MODELS = {"point": (1, 3), "soft": (4,)}


CONES = tuple(_CONES)
INTEGRATORS = tuple(_INTEGRATORS)
GRAVITY_MPS2 = 9.81


def _solimp(obj, name: str) -> None:
    """A MuJoCo solimp: 5 numbers (dmin, dmax, width, midpoint, power)."""
    value = getattr(obj, name)
    try:
        imp = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        imp = ()
    if len(imp) != 5 or not (0 < imp[0] <= imp[1] < 1 and imp[2] > 0):
        raise ConfigError(f"{name} = {value!r}: need 5 numbers (dmin, dmax, width, "
                          "midpoint, power) with 0 < dmin <= dmax < 1 and width > 0")
    object.__setattr__(obj, name, imp)


@dataclass(frozen=True)
class SceneConfig:
    """The MuJoCo scene: object, fingertips (``hand``), contact model. Reasons:
    docs/protocol.md.

    mu: sliding friction of tip-object contacts. density: the object's density in the sim,
    kg/m^3. timestep_s: MuJoCo timestep, s. gravity: MuJoCo gravity (-z) on. hand: the
    fingertips and their servos. impratio, noslip_iterations, cone, condim, integrator,
    solver_iterations, solver_tolerance: MuJoCo options of the same names.
    contact_timeconst_s, contact_dampratio: the contacts' solref, s and ratio;
    contact_solimp: their solimp. weld_timeconst_s, weld_solimp: the hold weld's.
    contact_model: ``CONTACT_MODELS`` key, "point" or "soft" (must agree with condim:
    point 3 or 1, soft 4). torsion_m: the soft contact's torsional friction coefficient, m
    (MuJoCo's geom ``friction[1]``; unused by point contacts, whose friction[1] stays 0).
    """

    SECTION = "simulation"
    mu: float = param(defaults.MU, "sliding friction of tip-object contacts in the sim",
                      lo=0.0, hi=10.0)
    density: float = param(defaults.DENSITY, "the object's density in the sim",
                           unit="kg/m^3", lo=0.0, hi=1e5, lo_open=True)
    timestep_s: float = param(0.002, "MuJoCo timestep", unit="s", lo=0.0, hi=0.01,
                              lo_open=True)
    gravity: bool = param(False, "MuJoCo gravity (-z) during settle and trials")
    hand: HandConfig = field(default_factory=HandConfig)
    impratio: float = param(30.0, "MuJoCo impratio (friction / normal stiffness)", lo=1.0,
                            hi=1000.0)
    noslip_iterations: int = param(10, "MuJoCo noslip iterations", lo=0, hi=1000)
    cone: str = param("elliptic", "MuJoCo friction cone", choices=CONES)
    condim: int = param(3, "MuJoCo contact dimension (fits contact_model)", lo=1, hi=6,
                        allowed="1, 3 (point) or 4 (soft)")
    integrator: str = param("implicitfast", "MuJoCo integrator", choices=INTEGRATORS)
    solver_iterations: int = param(100, "MuJoCo solver iterations", lo=1, hi=10000)
    solver_tolerance: float = param(1e-8, "MuJoCo solver tolerance", lo=0.0, hi=1.0)
    contact_timeconst_s: float = param(0.005, "contacts' solref[0] (>= 2 timesteps)",
                                       unit="s", lo=0.0, hi=1.0, lo_open=True)
    contact_dampratio: float = param(1.0, "contacts' solref[1]", lo=0.0, hi=10.0,
                                     lo_open=True)
    contact_solimp: tuple[float, ...] = param(
        (0.95, 0.99, 0.001, 0.5, 2.0), "contacts' solimp (dmin, dmax, width, midpoint, power)",
        allowed="5 numbers, 0 < dmin <= dmax < 1, width > 0")
    weld_timeconst_s: float = param(0.01, "the hold weld's solref[0] (>= 2 timesteps)",
                                    unit="s", lo=0.0, hi=1.0, lo_open=True)
    weld_solimp: tuple[float, ...] = param(
        (0.99, 0.999, 0.001, 0.5, 2.0), "the hold weld's solimp",
        allowed="5 numbers, 0 < dmin <= dmax < 1, width > 0")
    contact_model: str = param("point", "point (condim 3, as the point metrics) or soft "
                               "(condim 4, torsional friction)",
                               choices=lambda: tuple(CONTACT_MODELS))
    torsion_m: float = param(DEFAULT_TORSION_M, "soft contacts: twist <= torsion_m x normal "
                             "force", unit="m", lo=0.0, hi=0.1)

    def __post_init__(self) -> None:
        check(self)
        if not isinstance(self.hand, HandConfig):
            raise ConfigError(f"hand must be a HandConfig, got {type(self.hand).__name__}")
        if self.condim not in (1, 3, 4, 6):
            raise ConfigError(f"condim = {self.condim} must be 1, 3, 4 or 6 (MuJoCo)")
        _solimp(self, "contact_solimp")
        _solimp(self, "weld_solimp")
        for name in ("contact_timeconst_s", "weld_timeconst_s"):
            if getattr(self, name) < 2 * self.timestep_s:
                raise ConfigError(f"{name} = {getattr(self, name)} must be >= 2 x timestep_s "
                                  f"= {2 * self.timestep_s} (MuJoCo's soft-constraint "
                                  "stability rule)")
        self._check_contact_model()
        # kp / grip is fixed, so the servo stability (omega dt) is the hand's at this dt.
        self.hand.check_servo(self.timestep_s)

    def _check_contact_model(self) -> None:
        """contact_model names the physics, condim is MuJoCo's encoding of it: they must
        agree (one error naming both keys and the fix, never a silent override)."""
        allowed = CONTACT_MODELS[self.contact_model]
        if self.condim not in allowed:
            need = " or ".join(str(c) for c in allowed)
            other = [m for m, dims in CONTACT_MODELS.items() if self.condim in dims]
            hint = (f"contact_model = {other[0]!r} uses condim {self.condim}" if other else
                    f"condim {self.condim} (rolling friction) is in neither contact model")
            raise ConfigError(f"condim = {self.condim} does not fit contact_model = "
                              f"{self.contact_model!r} (needs condim {need}); {hint}: set "
                              f"condim = {allowed[-1]} or change contact_model")

    @property
    def geom_friction(self) -> list[float]:
        """MuJoCo geom friction (sliding, torsional, rolling) of every tip and part geom."""
        torsion = self.torsion_m if self.contact_model == "soft" else 0.0
        return [self.mu, torsion, 0.0]


def condim_of(contact_model: str) -> int:
    """The condim a contact model is simulated with (point 3, soft 4): what a config that
    names only the contact model gets."""
    return CONTACT_MODELS[contact_model][-1]


def scene_of(scene_keys: dict, hand_keys: dict) -> SceneConfig:
    """A SceneConfig from the keys given (a command's flags), the rest defaults; the
    contact model alone is a complete setting (it brings its condim), as in a sweep."""
    if "contact_model" in scene_keys and "condim" not in scene_keys \
            and scene_keys["contact_model"] in CONTACT_MODELS:
        scene_keys = scene_keys | {"condim": condim_of(scene_keys["contact_model"])}
    return SceneConfig(hand=HandConfig(**hand_keys), **scene_keys)


def with_contact_model(scene: SceneConfig, contact_model: str) -> SceneConfig:
    """``scene`` with ``contact_model`` and the condim it needs (3 point, 4 soft)."""
    import dataclasses
    if contact_model not in CONTACT_MODELS:
        raise ConfigError(f"contact_model = {contact_model!r}; allowed "
                          f"{', '.join(CONTACT_MODELS)}")
    return dataclasses.replace(scene, contact_model=contact_model,
                               condim=condim_of(contact_model))


@dataclass(frozen=True, eq=False)
class SceneInfo:
    """Indices into a compiled scene that the shake protocol needs.

    object_body: body id of the object; object_dof (6,) address of its free joint's dofs;
    finger_qpos (4, 3) joint qpos addresses (normal, t1, t2) per fingertip; finger_bodies
    (4,); finger_actuators (4, 3) actuator ids in the same order; finger_geoms (4,);
    object_geoms (P,); weld: equality id of the hold weld; frames (4, 3, 3) rows n_in, t1,
    t2 per finger (object frame = world at t = 0); finger: the finger model; n_parts.
    """

    object_body: int
    object_dof: np.ndarray
    finger_qpos: np.ndarray
    finger_bodies: np.ndarray
    finger_actuators: np.ndarray
    finger_geoms: np.ndarray
    object_geoms: np.ndarray
    weld: int
    frames: np.ndarray
    finger: str
    n_parts: int


def _rotation_to_quat(rot: np.ndarray) -> np.ndarray:
    """Rotation matrix (columns = body axes in world) -> MuJoCo quaternion (w, x, y, z)."""
    import mujoco
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).ravel())
    return q


def object_parts(obj, decomposition=None):
    """The convex collision parts of ``obj``: ``decomposition.parts`` (CoACD, cached)."""
    if decomposition is None:
        from harness.geometry.decomposition import decompose
        decomposition = decompose(obj)
    if not decomposition.parts:
        raise SimulationError(f"object {obj.name!r}: the decomposition has no parts; "
                              "decompose it again with a lower CoACD threshold")
    return decomposition.parts


def _check_grasp(points, normals) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(points, dtype=float)
    n = np.asarray(normals, dtype=float)
    if p.shape != (N_FINGERS, 3) or n.shape != (N_FINGERS, 3):
        raise SimulationError(f"a scene needs (4, 3) contact points and normals, got "
                              f"{p.shape} and {n.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(n))):
        raise SimulationError("contact points and normals must be finite numbers")
    norms = np.linalg.norm(n, axis=1)
    if np.any(np.abs(norms - 1) > 1e-3):
        raise SimulationError(f"normals must be unit vectors, got lengths {norms}")
    return p, n / norms[:, None]


def _set_contact(geom, c: SceneConfig) -> None:
    """The contact model shared by every tip and part geom.

    MuJoCo combines a contact's two geoms by the larger condim and, per component, the
    larger friction: tips and parts get the same values, so the contact has exactly them.
    """
    geom.condim = c.condim
    geom.friction = c.geom_friction  # point: (mu, 0, 0); soft: (mu, torsion_m, 0)
    geom.solref = [c.contact_timeconst_s, c.contact_dampratio]
    geom.solimp = list(c.contact_solimp)


def _set_options(spec, c: SceneConfig) -> None:
    """Physics options and the compiler flags (explicit inertials, auto limits)."""
    import mujoco
    opt = spec.option
    opt.timestep = c.timestep_s
    # Protocol: gravity off, the disturbance is the load (on: -z, for the gravity tests).
    opt.gravity = [0.0, 0.0, -GRAVITY_MPS2 if c.gravity else 0.0]
    opt.integrator = getattr(mujoco.mjtIntegrator, _INTEGRATORS[c.integrator])
    opt.cone = getattr(mujoco.mjtCone, _CONES[c.cone])
    opt.impratio = c.impratio
    opt.iterations = c.solver_iterations
    opt.tolerance = c.solver_tolerance
    opt.noslip_iterations = c.noslip_iterations
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = True


def _add_object(spec, obj, parts, c: SceneConfig) -> None:
    """The free object body: explicit mass properties, one mesh geom per convex part."""
    import mujoco
    body = spec.worldbody.add_body(name=OBJECT_BODY)
    body.add_freejoint(name="object_free")
    body.explicitinertial = True
    body.mass = float(obj.mass)
    body.ipos = np.asarray(obj.center_mass, dtype=float)
    inertia = np.asarray(obj.inertia, dtype=float)
    body.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2],
                        inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    for k, (v, f) in enumerate(parts):
        mesh = spec.add_mesh(name=f"part{k}")
        mesh.uservert = np.asarray(v, dtype=np.float32).ravel().tolist()
        mesh.userface = np.asarray(f, dtype=np.int32).ravel().tolist()
        # Mass comes from the body's explicit inertial; the parts' shells are only for the
        # compiler's own bookkeeping (shell never fails on thin parts).
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        g = body.add_geom(name=f"part{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"part{k}")
        g.contype, g.conaffinity = _OBJECT_CONTYPE, _OBJECT_CONAFFINITY
        _set_contact(g, c)
        g.rgba = _OBJECT_RGBA


def _add_fingers(spec, p: np.ndarray, n_out: np.ndarray, frames: np.ndarray,
                 c: SceneConfig) -> None:
    """Four fingertip spheres on three slide joints each, with force-limited servos."""
    import mujoco
    hand = c.hand
    r = hand.fingertip_radius_m
    kp = (hand.kp_normal_n_per_m, hand.kp_tangent_n_per_m, hand.kp_tangent_n_per_m)
    limit = hand.force_limit_n
    # Joint damping at finger_damping_ratio of critical (2 sqrt(kp m)); passive damping is
    # integrated implicitly by implicitfast, so it adds no stability limit.
    damping = tuple(hand.damping_n_s_per_m(k) for k in kp)
    for i in range(N_FINGERS):
        fb = spec.worldbody.add_body(name=f"finger{i}")
        # Joint zero: sphere centre one radius outside the contact point along the normal.
        fb.pos = p[i] + r * n_out[i]
        fb.quat = _rotation_to_quat(frames[i].T)  # body x = n_in, y = t1, z = t2
        for a in range(3):
            j = fb.add_joint(name=f"finger{i}_{_AXES[a]}", type=mujoco.mjtJoint.mjJNT_SLIDE)
            j.axis = np.eye(3)[a]
            j.damping = [damping[a], 0.0, 0.0]  # mujoco 4: damping polynomial coefficients
        g = fb.add_geom(name=f"tip{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0])
        g.contype, g.conaffinity = _FINGER_CONTYPE, _FINGER_CONAFFINITY
        _set_contact(g, c)
        g.rgba = _FINGER_RGBA[i]
        # Explicit mass (inertiafromgeom is off): a solid sphere of the fingertip mass.
        fb.explicitinertial = True
        fb.mass = hand.finger_mass_kg
        fb.ipos, fb.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # (spec default is NaN)
        # (fullinertia, not diaginertia: MuJoCo 4's XML writer drops a body's <inertial>
        # when only diaginertia is set, and the exported scene would not compile.)
        i_tip = 0.4 * hand.finger_mass_kg * r * r
        fb.fullinertia = [i_tip, i_tip, i_tip, 0.0, 0.0, 0.0]
        for a in range(3):
            act = spec.add_actuator(name=f"finger{i}_{_AXES[a]}_servo",
                                    target=f"finger{i}_{_AXES[a]}",
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=kp[a])
            act.forcelimited = True
            act.forcerange = [-limit, limit]


def _add_hold_weld(spec, c: SceneConfig) -> None:
    """The weld of the object to the world, active during approach and squeeze."""
    import mujoco
    eq = spec.add_equality(name=WELD_NAME, type=mujoco.mjtEq.mjEQ_WELD,
                           objtype=mujoco.mjtObj.mjOBJ_BODY, name1=OBJECT_BODY)
    eq.active = True
    # Anchor at the body origin and relpose = identity (the object frame is the world at
    # t = 0): MjSpec's default data puts the anchor 1 m off the body (0, 1, 0), which
    # turns the weld's rotational softness into mm of drift under the squeeze.
    eq.data = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    eq.solref = [c.weld_timeconst_s, 1.0]
    eq.solimp = list(c.weld_solimp)


def build_spec(obj, grasp_points, grasp_normals, config: SceneConfig, decomposition=None,
               frames=None):
    """The MjSpec of one grasp's scene (not compiled). See the module docstring.

    The servo stiffnesses, force limits and finger model are ``config.hand``'s. frames
    (4, 3, 3) rows (n_in, t1, t2): the fingers' servo frames when they are not the contact
    frames of the normals (execution noise: the finger approaches along its own tilted
    direction, harness.sim.execution); None: ``contact_frames(grasp_normals)``.
    """
    import mujoco

    if not isinstance(config, SceneConfig):
        raise ConfigError(f"scene config must be a SceneConfig, got {type(config).__name__}")
    p, n_out = _check_grasp(grasp_points, grasp_normals)
    parts = object_parts(obj, decomposition)
    spec = mujoco.MjSpec()
    spec.modelname = f"grasp_{obj.name}"
    _set_options(spec, config)
    _add_object(spec, obj, parts, config)
    _add_fingers(spec, p, n_out, contact_frames(n_out) if frames is None
                 else np.asarray(frames, float), config)
    _add_hold_weld(spec, config)
    return spec


def build_scene(obj, grasp_points, grasp_normals, config: SceneConfig, decomposition=None,
                frames=None):
    """Compile one grasp's scene -> ``(mujoco.MjModel, SceneInfo)``.

    grasp_points (4, 3) m and grasp_normals (4, 3) outward unit, object frame.
    config: the scene's ``SceneConfig`` (its ``hand`` sets the fingers). frames: the
    fingers' servo frames (:func:`build_spec`; None: the normals' contact frames).
    """
    spec = build_spec(obj, grasp_points, grasp_normals, config, decomposition, frames)
    try:
        model = spec.compile()
    except Exception as exc:  # mujoco raises ValueError with the compiler's message
        raise SimulationError(f"object {obj.name!r}: MuJoCo could not compile the scene: "
                              f"{exc}; check the mesh (harness objects) and its "
                              "decomposition") from exc
    return model, scene_info(model, grasp_normals, config.hand.finger, frames)


def scene_info(model, grasp_normals, finger: str = "compliant", frames=None) -> SceneInfo:
    """Look up the ids the protocol needs in a compiled scene (frames: as build_spec's)."""
    import mujoco

    def jid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def aid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    fj = np.array([[jid(f"finger{i}_{a}") for a in _AXES] for i in range(N_FINGERS)])
    obj_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    free = jid("object_free")
    da = int(model.jnt_dofadr[free])
    geoms = np.flatnonzero(model.geom_bodyid == obj_body)
    return SceneInfo(
        object_body=obj_body, object_dof=np.arange(da, da + 6),
        finger_qpos=model.jnt_qposadr[fj],
        finger_bodies=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                  f"finger{i}") for i in range(N_FINGERS)]),
        finger_actuators=np.array([[aid(f"finger{i}_{a}_servo") for a in _AXES]
                                   for i in range(N_FINGERS)]),
        finger_geoms=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"tip{i}")
                               for i in range(N_FINGERS)]),
        object_geoms=geoms,
        weld=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, WELD_NAME),
        frames=(contact_frames(np.asarray(grasp_normals, dtype=float)) if frames is None
                else np.asarray(frames, dtype=float)),
        finger=finger, n_parts=len(geoms))


def export_scene(obj, grasps, index: int, out_dir: str | Path, config: SceneConfig,
                 decomposition=None) -> Path:
    """Write ``out_dir/scene.xml`` and one STL per part for grasp row ``index``.

    The file is self-contained (meshes next to it, relative paths) and opens with
    ``python -m mujoco.viewer --mjcf out_dir/scene.xml``. The fingertips are placed at
    their squeezed targets (normal servo control set in a keyframe ``squeezed``; compliant
    fingers whatever ``config.hand.finger`` says, equal grip ``config.hand.grip_force_n``).
    The scene is the one the shake simulates: at ``config.density``, in the scene frame
    (harness.sim.frame: the object frame shifted so the centre of mass is the origin,
    coordinates quantised), so the file replays the trials' geometry and mass; its
    world = object frame - ``obj.center_mass``.
    Returns the scene.xml path.
    """
    import dataclasses

    import mujoco
    import trimesh

    if len(grasps) == 0:
        raise SimulationError("the grasp file has no grasps: nothing to export")
    if not 0 <= index < len(grasps):
        raise SimulationError(f"grasp index {index} out of range: the file has "
                              f"{len(grasps)} grasps (use 0..{len(grasps) - 1})")
    config = dataclasses.replace(config, hand=dataclasses.replace(config.hand,
                                                                  finger="compliant"))
    from harness.sim.frame import sim_frame
    frame = sim_frame(obj, config, decomposition)
    obj, decomposition = frame.obj, frame.decomposition
    pts, nrm = frame.points(grasps.points[index]), grasps.normals[index]
    # compile once before anything is written: a scene MuJoCo refuses leaves no files and
    # gives build_scene's one-line SimulationError, not the compiler's raw ValueError
    build_scene(obj, pts, nrm, config, decomposition)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    spec = build_spec(obj, pts, nrm, config, decomposition)
    spec.modelname = f"grasp_{obj.name}_{int(grasps.grasp_ids[index])}"
    spec.meshdir = str(out.resolve())  # for compiling here; the file says "." (relative)
    parts = object_parts(obj, decomposition)
    for k, (v, f) in enumerate(parts):
        fname = f"part{k}.stl"
        trimesh.Trimesh(np.asarray(v), np.asarray(f), process=False).export(out / fname)
        m = spec.mesh(f"part{k}")
        m.file = fname
        m.uservert = []
        m.userface = []
    # Keyframe: servo targets at the squeeze, so the viewer shows the grasp being held.
    model = spec.compile()
    ctrl = np.zeros(model.nu)
    info = scene_info(model, nrm)
    ctrl[info.finger_actuators[:, 0]] = config.hand.squeeze_depth_m
    key = spec.add_key(name="squeezed")
    key.qpos = model.qpos0.tolist()
    key.ctrl = ctrl.tolist()
    xml = spec.to_xml()  # (to_xml recompiles, so the absolute meshdir must stay until here)
    # Relative mesh paths: MuJoCo resolves them against the folder of scene.xml.
    xml = xml.replace(f'meshdir="{spec.meshdir}"', 'meshdir="."')
    xml = _with_inertials(xml, model)
    path = out / "scene.xml"
    tmp = out / ".scene.xml.tmp"
    tmp.write_text(xml)
    tmp.replace(path)
    # Check what we wrote compiles from disk (meshes found, same mass).
    check = mujoco.MjModel.from_xml_path(str(path))
    if abs(check.body_mass[info.object_body] - obj.mass) > 1e-9 * max(obj.mass, 1.0):
        raise SimulationError(f"exported scene {path} has object mass "
                              f"{check.body_mass[info.object_body]} kg, expected {obj.mass}")
    return path


def _with_inertials(xml: str, model) -> str:
    """Write every body's compiled mass properties into the XML as ``<inertial>``.

    MuJoCo 4.0's XML writer drops a body's explicit ``<inertial>`` when its position is
    zero (e.g. a box centred at its com), and the file would then not compile (or get a
    different mass); the compiled values are written back at full precision instead.
    """
    import xml.etree.ElementTree as ET

    import mujoco

    root = ET.fromstring(xml)
    for el in root.iter("body"):
        name = el.get("name")
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) if name else -1
        if bid < 0:
            continue
        for old in el.findall("inertial"):
            el.remove(old)
        inert = ET.Element("inertial", {
            "pos": " ".join(repr(float(x)) for x in model.body_ipos[bid]),
            "quat": " ".join(repr(float(x)) for x in model.body_iquat[bid]),
            "mass": repr(float(model.body_mass[bid])),
            "diaginertia": " ".join(repr(float(x)) for x in model.body_inertia[bid])})
        el.insert(0, inert)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
