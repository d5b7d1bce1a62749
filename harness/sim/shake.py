"""Shake: does a four-fingertip grasp hold when the object is pushed? (MuJoCo)

Protocol per grasp (values and reasons: docs/protocol.md):

0. **geometry**: each planned contact is compared with the collision geometry (the CoACD
   parts): signed distance and normal angle. Over max(``geometry_tol_m``,
   ``geometry_tol_rho`` x rho) /
   ``geometry_tol_deg`` => ``geometry_mismatch`` (the simulation would test the parts, not
   the planned grasp); the trials are not run.
1. **approach** (object welded to the world): the fingertips start ``approach_gap_m``
   outside the surface on their normals; the normal servo targets ramp in to their
   squeeze depth (command / kp_normal of the finger model).
2. **squeeze** (still welded): the grip controller's forces (harness.sim.controllers;
   ``measured`` computes them here from the contacts MuJoCo reports at first touch) are
   commanded; one force-feedback correction of the targets 3/4 into the squeeze.
3. **settle**: the weld is released and the grasp alone holds the object. Displacement
   over the settle tolerance (``max(settle_translation_tol_m, settle_translation_tol_rho *
   rho)``, ``settle_rotation_tol_deg``) => ``settle_failed``; a fingertip pressing less
   than ``min_contact_force_ratio`` x its command => ``no_contact``; a tip force above
   ``jam_force_ratio`` x the per-finger limit => ``jammed``. The settled state is saved.
4. **disturb**, once per trial: restore the settled state, apply the wrench at the centre
   of mass (``data.xfrc_applied``, world frame) with the ``profile`` (step: constant;
   ramp: growing at ``ramp_rate`` grip/s until the grasp breaks; shake: a sinusoid of the
   trial's amplitude at ``shake_frequency_hz``) for the window. After each check: NaN /
   inf, MuJoCo warnings or excessive speeds => ``unstable``; a jam => ``jammed``; past
   ``leave_factor`` x tolerance => ``dropped`` (stop early). A step trial under a load also
   stops once its outcome is decided (``early_exit``: no threshold still uncrossed can be
   reached in the rest of the window at ``early_exit_safety`` x the pose / slip rates of
   the last two checks; validated against the full window: docs/protocol.md); its maxima
   are then over the simulated part of the window, and ``sim_steps`` says how long it ran.

``held`` = none of the above and, over the checks, translation of the centre of mass <
``translation_tol_m``, rotation < ``rotation_tol_deg`` and tangential slip of every
fingertip on the object (its centre in the object frame, the planned normal component
removed) < ``slip_tol_m``. Otherwise ``moved`` (pose) or ``slipped`` (only slip).

Disturbances live in the rho-scaled wrench space of the metrics (ARCHITECTURE.md):
a unit direction ``u = (u_f, u_t)`` at relative magnitude ``m`` is the wrench
``m * grip_force_n * (u_f, rho * u_t)`` (N, N m). A compliant grip keeps the total normal
force near 4 x grip, so the break is ~ 4 eps_L1 in these units (docs/protocol.md); the
analytic capacities per direction are written in the same units (``capacity_*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.core.errors import ConfigError
from harness.geometry.collision import part_planes, union_signed_distance
from harness.sim.controllers import CONTROLLERS, commanded_grip, model_grip
from harness.sim.scene import FINGERS, GRAVITY_MPS2, SceneConfig, _choice, _integer, _real

AXIS_LABELS = ("+fx", "-fx", "+fy", "-fy", "+fz", "-fz", "+tx", "-tx", "+ty", "-ty", "+tz", "-tz")
GRAVITY_LABELS = ("+gx", "-gx", "+gy", "-gy", "+gz", "-gz")
CONTROL_LABEL = "none"
MODES = ("fixed", "bisect")
PROFILES = ("step", "ramp", "shake")
# Grasp-level outcomes (the trials are not run) and trial-level outcomes.
GRASP_STATUSES = ("geometry_mismatch", "settle_unstable", "settle_failed", "no_contact",
                  "jammed")
NOT_DISTURBED_STATUSES = GRASP_STATUSES   # the trials of such a grasp are not run
TRIAL_STATUSES = ("held", "moved", "slipped", "dropped", "jammed", "unstable")
TRIAL_COLUMNS = ["grasp_id", "disturbance_id", "direction", "control", "controller", "finger",
                 "profile", "fx", "fy", "fz", "tx", "ty", "tz", "magnitude", "held",
                 "translation_m", "rotation_deg", "max_slip_m", "max_tip_force_n",
                 "max_penetration_m", "unstable", "status", "break_magnitude", "settled",
                 "settle_translation_m", "settle_rotation_deg", "grip_force_min_n",
                 "grip_force_max_n", "grip_balanced", "geometry_distance_m",
                 "geometry_angle_deg", "contact_normal_error_deg", "capacity_l1",
                 "capacity_linf", "capacity_l1_circ", "capacity_linf_circ", "sim_steps"]
# capacity name -> (budget model, cone) of harness.analytic.capacity.direction_capacity
CAPACITY_COLUMNS = {"l1": ("l1", "linear"), "linf": ("linf", "linear"),
                    "l1_circ": ("l1", "circular"), "linf_circ": ("linf", "circular")}
# ShakeConfig fields of the [disturbances] TOML section; the rest are [simulation].
DISTURBANCE_FIELDS = ("magnitudes", "directions", "mode", "profile", "bisect_max",
                      "bisect_iters", "ramp_rate", "ramp_max", "shake_frequency_hz",
                      "control_trial", "step_rise_rate")
# MuJoCo warnings that mean the integration cannot be trusted (mjtWarning).
_BAD_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL",
                 "mjWARN_CONTACTFULL", "mjWARN_CNSTRFULL")


# More random directions than this per grasp is a typo, not an experiment: at the ~200 step
# trials/s per core measured by benchmarks/shake.py (2026-12-14, v2.1, with the early exit,
# capacity columns left out), 1,000 directions cost ~5 s of one core per grasp and
# magnitude, and the 10^7 of issue 11 ~13 h.
MAX_RANDOM_DIRECTIONS = 1000


def _parse_directions(spec: str) -> tuple[bool, int, bool]:
    """'axes' | 'random:K' | 'gravity' joined by '+' -> (use_axes, K, use_gravity)."""
    use_axes, k, grav = False, 0, False
    for part in str(spec).split("+"):
        part = part.strip()
        if part == "axes" and not use_axes:
            use_axes = True
        elif part == "gravity" and not grav:
            grav = True
        elif part.startswith("random:") and k == 0:
            try:
                k = int(part.split(":", 1)[1])
            except ValueError:
                k = -1
            if not 1 <= k <= MAX_RANDOM_DIRECTIONS:
                raise ConfigError(f"directions: {spec!r}: K in random:K must be an integer "
                                  f"in [1, {MAX_RANDOM_DIRECTIONS}] (e.g. random:20)")
        else:
            raise ConfigError(f"directions: {spec!r} is not understood; use 'axes', "
                              "'random:K', 'gravity' or a '+' of them (e.g. axes+random:K)")
    return use_axes, k, grav


@dataclass(frozen=True)
class ShakeConfig:
    """The shake protocol (the scene is ``SceneConfig``). Reasons: docs/protocol.md."""

    grip_force_n: float = 10.0           # mean normal force per fingertip, N
    controller: str = "oracle"           # CONTROLLERS: what the grip is computed from
    finger: str = "compliant"            # FINGERS: position servo | normal-force regulated
    profile: str = "step"                # PROFILES
    magnitudes: tuple[float, ...] = (0.25, 0.5, 1.0)  # disturbance / grip (fixed mode)
    directions: str = "axes"             # "axes" | "random:K" | "gravity", joined by "+"
    mode: str = "fixed"                  # "fixed" | "bisect" (step and shake profiles)
    bisect_max: float = 4.0              # bisection bracket [0, bisect_max] x grip
    bisect_iters: int = 8                # halvings: resolution bisect_max / 2**iters
    ramp_rate: float = 0.5               # ramp profile: grip units per second (docs)
    ramp_max: float = 4.0                # ramp profile: stop (held) at this magnitude
    shake_frequency_hz: float = 2.0      # shake profile: sinusoid frequency
    profile_update_steps: int = 5        # ramp / shake / step rise: steps between updates
    step_rise_rate: float = math.inf     # step: rises at this many grip/s, then window_s
    control_trial: bool = True           # one zero-disturbance trial per grasp (creep)
    # Step trials stop once their outcome is decided (docs/protocol.md, "early exit"):
    # after early_exit_min_s of full load, when the pose and slip rates over the last two
    # checks x early_exit_safety x the remaining window cannot reach a tolerance (or the
    # leave threshold) not yet crossed. False: every step trial runs its whole window.
    early_exit: bool = True
    early_exit_min_s: float = 0.1
    early_exit_safety: float = 4.0
    # trials.csv's analytic capacity columns (CAPACITY_COLUMNS); the circular-cone ones
    # cost ~10 ms per grasp x direction (column generation), more than the trials of a
    # fixed-magnitude sweep, so a sweep may leave them out (their columns are then NaN)
    capacities: tuple[str, ...] = ("l1", "linf", "l1_circ", "linf_circ")
    window_s: float = 1.0                # step / shake disturbance duration
    approach_s: float = 0.1
    squeeze_s: float = 0.2
    settle_s: float = 0.4                # residual settling < 0.05 deg after it (docs)
    approach_gap_m: float = 0.005        # fingertips start this far outside the surface
    translation_tol_m: float = 0.01      # held: com moved less than this ...
    rotation_tol_deg: float = 10.0       # ... rotated less than this ...
    slip_tol_m: float = 0.005            # ... and no fingertip slid further than this
    settle_translation_tol_m: float = 0.001   # settle: larger of this and ...
    settle_translation_tol_rho: float = 0.05  # ... this x rho (measured sag: docs)
    settle_rotation_tol_deg: float = 3.0     # measured max 2.06 deg (cup, gravity on)
    geometry_tol_m: float = 0.002        # planned contact vs collision parts: distance,
    geometry_tol_rho: float = 0.02       # the larger of this and this x rho (large meshes) ...
    geometry_tol_deg: float = 15.0       # ... and normal angle
    jam_force_ratio: float = 2.0         # a tip force > this x the per-finger limit: jammed
    friction_use: float = 0.9            # balanced forces stay within this fraction of mu
    friction_use_fallback: float = 0.99  # ... or this one when none fits the first (0: off)
    grip_force_bounds: tuple[float, float] = (0.1, 2.5)  # balanced normals, x grip
    force_correction_max_m: float = 0.001  # the one force-feedback step moves targets <= this
    min_contact_force_ratio: float = 0.25  # each fingertip must press >= this x its force
    noise_position_m: float = 0.001      # noisy controller: contact position σ ...
    noise_normal_deg: float = 2.0        # ... normal σ ...
    noise_mu: float = 0.05               # ... mu estimate σ ...
    noise_com_m: float = 0.001           # ... centre-of-mass σ
    leave_factor: float = 2.0            # stop a trial once past this x tolerance
    check_every_steps: int = 25          # steps per mj_step(nstep) chunk between checks
    max_speed_mps: float = 50.0          # faster than this => blown up (unstable)
    max_angular_speed_rad_s: float = 2000.0
    seed: int = 0

    def __post_init__(self) -> None:
        _real(self, "grip_force_n", 0.0, 1000.0)
        _choice(self, "controller", CONTROLLERS)
        _choice(self, "finger", FINGERS)
        _choice(self, "profile", PROFILES)
        mags = self.magnitudes
        try:
            mags = tuple(float(m) for m in (mags if isinstance(mags, (tuple, list)) else ()))
        except (TypeError, ValueError):
            raise ConfigError(f"magnitudes must be numbers, got {self.magnitudes!r}") from None
        if not mags or not all(math.isfinite(m) and m >= 0 for m in mags):
            raise ConfigError(f"magnitudes = {self.magnitudes!r}: give one or more finite "
                              "numbers >= 0 (relative to the grip force), e.g. 0.25 0.5 1")
        object.__setattr__(self, "magnitudes", mags)
        _parse_directions(self.directions)
        _choice(self, "mode", MODES)
        if self.profile == "ramp" and self.mode == "bisect":
            raise ConfigError("mode = 'bisect' does not apply to profile = 'ramp' (a ramp "
                              "finds the breaking magnitude itself); use mode = 'fixed'")
        _real(self, "bisect_max", 0.0, 1e6)
        _integer(self, "bisect_iters", 1, 30)
        _real(self, "ramp_rate", 0.0, 1e4)
        _real(self, "ramp_max", 0.0, 1e6)
        _real(self, "shake_frequency_hz", 0.0, 1e3)
        _integer(self, "profile_update_steps", 1, 10000)
        if not (isinstance(self.step_rise_rate, (int, float)) and self.step_rise_rate == math.inf):
            _real(self, "step_rise_rate", 0.0, 1e6)
        object.__setattr__(self, "step_rise_rate", float(self.step_rise_rate))
        if not isinstance(self.control_trial, (bool, np.bool_)):
            raise ConfigError(f"control_trial = {self.control_trial!r} must be true or false")
        object.__setattr__(self, "control_trial", bool(self.control_trial))
        if not isinstance(self.early_exit, (bool, np.bool_)):
            raise ConfigError(f"early_exit = {self.early_exit!r} must be true or false")
        object.__setattr__(self, "early_exit", bool(self.early_exit))
        _real(self, "early_exit_min_s", 0.0, 60.0, lo_open=False)
        _real(self, "early_exit_safety", 1.0, 1e6, lo_open=False)
        caps = tuple(self.capacities)
        bad = [c for c in caps if c not in CAPACITY_COLUMNS]
        if bad or len(set(caps)) != len(caps):
            raise ConfigError(f"capacities = {self.capacities!r}: give distinct names out of "
                              f"{', '.join(CAPACITY_COLUMNS)} (or none)")
        object.__setattr__(self, "capacities", caps)
        _real(self, "window_s", 0.0, 60.0)
        _real(self, "approach_s", 0.0, 10.0)
        _real(self, "squeeze_s", 0.0, 10.0)
        _real(self, "settle_s", 0.0, 10.0)
        _real(self, "approach_gap_m", 0.0, 0.1)
        _real(self, "translation_tol_m", 0.0, 1.0)
        _real(self, "rotation_tol_deg", 0.0, 180.0)
        _real(self, "slip_tol_m", 0.0, 1.0)
        _real(self, "settle_translation_tol_m", 0.0, 1.0)
        _real(self, "settle_translation_tol_rho", 0.0, 1.0, lo_open=False)
        _real(self, "settle_rotation_tol_deg", 0.0, 180.0)
        _real(self, "geometry_tol_m", 0.0, 1.0)
        _real(self, "geometry_tol_rho", 0.0, 1.0, lo_open=False)
        _real(self, "geometry_tol_deg", 0.0, 180.0)
        _real(self, "jam_force_ratio", 1.0, 1e6)
        _real(self, "friction_use", 0.0, 1.0, hi_open=True)
        if self.friction_use_fallback != 0:
            _real(self, "friction_use_fallback", self.friction_use, 1.0, lo_open=False,
                  hi_open=True)
        try:
            lo_b, hi_b = (float(x) for x in self.grip_force_bounds)
        except (TypeError, ValueError):
            lo_b = hi_b = math.nan
        if not (0 < lo_b <= 1 <= hi_b):
            raise ConfigError(f"grip_force_bounds = {self.grip_force_bounds!r}: need (lo, hi) "
                              "with 0 < lo <= 1 <= hi (x grip; hi at most the scene's "
                              "finger_force_limit_ratio)")
        object.__setattr__(self, "grip_force_bounds", (lo_b, hi_b))
        _real(self, "force_correction_max_m", 0.0, 0.01, lo_open=False)
        _real(self, "min_contact_force_ratio", 0.0, 1.0, lo_open=False)
        for name in ("noise_position_m", "noise_normal_deg", "noise_mu", "noise_com_m"):
            _real(self, name, 0.0, 90.0 if name == "noise_normal_deg" else 1.0,
                  lo_open=False)
        _real(self, "leave_factor", 1.0, 100.0, lo_open=False)
        _integer(self, "check_every_steps", 1, 100000)
        _real(self, "max_speed_mps", 0.0, 1e6)
        _real(self, "max_angular_speed_rad_s", 0.0, 1e8)
        _integer(self, "seed", 0, 2**63 - 1)

    @property
    def noise_sigmas(self) -> tuple[float, float, float, float]:
        """(position m, normal deg, mu, com m) of the noisy controller."""
        return (self.noise_position_m, self.noise_normal_deg, self.noise_mu, self.noise_com_m)

    def check_scene(self, scene: SceneConfig) -> None:
        """Cross-checks between the protocol and the scene (named fields)."""
        if self.grip_force_bounds[1] > scene.finger_force_limit_ratio:
            raise ConfigError(f"grip_force_bounds = {self.grip_force_bounds}: hi must be <= "
                              f"finger_force_limit_ratio ({scene.finger_force_limit_ratio})")
        scene.check_servo(self.grip_force_n)


# ---- disturbances ----------------------------------------------------------------------------
def disturbance_directions(shake: ShakeConfig, grasp_id: int) -> tuple[np.ndarray, list[str]]:
    """Unit directions (D, 6) in the rho-scaled wrench space and their labels.

    Axes first (``AXIS_LABELS`` order), then K random unit 6-vectors drawn from a Generator
    seeded by ``SeedSequence([shake.seed, grasp_id])`` (independent of worker count/order),
    then the six gravity directions (``GRAVITY_LABELS``: force axes, magnitude = the
    object's weight, DexGraspNet's test).
    """
    use_axes, k, grav = _parse_directions(shake.directions)
    dirs, labels = [], []
    eye = np.eye(6)
    if use_axes:
        dirs.append(np.stack([s * eye[a] for a in range(6) for s in (1.0, -1.0)]))
        labels += list(AXIS_LABELS)
    if k:
        gid = int(grasp_id) % (2**63)
        rng = np.random.default_rng(np.random.SeedSequence([int(shake.seed), gid]))
        u = rng.standard_normal((k, 6))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        dirs.append(u)
        labels += [f"r{j}" for j in range(k)]
    if grav:
        dirs.append(np.stack([s * eye[a] for a in range(3) for s in (1.0, -1.0)]))
        labels += list(GRAVITY_LABELS)
    return np.concatenate(dirs), labels


def scaled_wrench(direction: np.ndarray, magnitude: float, grip_force_n: float,
                  rho: float) -> np.ndarray:
    """Unit scaled direction -> physical wrench (f N, tau N m) = m * grip * (u_f, rho u_t)."""
    d = np.asarray(direction, dtype=float)
    s = float(magnitude) * float(grip_force_n)
    # (+ 0.0 turns -0.0 into 0.0 so the table reads cleanly)
    return np.concatenate([s * d[..., :3], s * rho * d[..., 3:]], axis=-1) + 0.0


# ---- contact geometry agreement ----------------------------------------------------------
# part_planes / union_signed_distance: harness.geometry.collision (one implementation,
# shared with the planner's collision-surface sampler)


def project_to_parts(points, planes, iterations: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) moved onto the surface of the union of the collision parts ->
    (points (N, 3), outward facet normals (N, 3)), object frame.

    Each iteration steps by the union's signed distance along the attaining facet's normal
    (exact for a point whose nearest surface point lies inside a facet; a point inside two
    overlapping parts leaves the deeper one first, hence the iterations). For planning on
    the collision surface: project the mesh's surface samples and plan on them.
    """
    q = np.array(points, dtype=float, copy=True)
    nrm = np.zeros_like(q)
    for _ in range(int(iterations)):
        d, nrm = union_signed_distance(q, planes)
        q = q - d[:, None] * nrm
    return q, nrm


def geometry_agreement(points, normals, planes) -> tuple[np.ndarray, np.ndarray]:
    """Planned contacts vs the collision parts -> (signed distance (4,) m, angle (4,) deg).

    The union of the parts has signed distance min_k sdf_k; per part the signed distance
    is approximated by ``max_f n_f . p + d_f`` (exact inside, and outside wherever the
    nearest point lies on a facet's interior; a lower bound near edges). The angle is
    between the planned outward normal and the normal of that facet of the part that
    attains the minimum. A mesh contact on the parts' surface has distance ~0, angle ~0.
    """
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    best = np.full(len(p), np.inf)
    ang = np.zeros(len(p))
    for eq in planes:
        s = p @ eq[:, :3].T + eq[:, 3]             # (4, F)
        k = np.argmax(s, axis=1)
        sk = s[np.arange(len(p)), k]
        better = sk < best
        cos = np.clip(np.sum(eq[k, :3] * n, axis=1), -1.0, 1.0)
        ang = np.where(better, np.degrees(np.arccos(cos)), ang)
        best = np.where(better, sk, best)
    return best, ang


# ---- simulation ------------------------------------------------------------------------------
class _Sim:
    """One grasp's compiled scene, its settled state and the trial loop."""

    def __init__(self, model, info, scene: SceneConfig, shake: ShakeConfig,
                 forces_world: np.ndarray, balanced: bool, rho: float):
        import mujoco
        self.mj = mujoco
        self.m, self.info, self.sc, self.c = model, info, scene, shake
        self.d = mujoco.MjData(model)
        self.body = info.object_body
        self.rho = float(rho)
        self.warn_ids = [int(getattr(mujoco.mjtWarning, w)) for w in _BAD_WARNINGS]
        self.state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.state = None
        self.steps = 0
        self.set_grip(forces_world, balanced)
        self.limit = scene.force_limit_n(shake.grip_force_n)
        self.jam_n = shake.jam_force_ratio * self.limit
        self.kp_n = scene.kp_normal(shake.grip_force_n, info.finger)
        self.kp_t = scene.kp_tangent(shake.grip_force_n)
        self.normal_err_deg = math.nan
        self._tip_of_geom = np.full(model.ngeom, -1)
        self._tip_of_geom[info.finger_geoms] = np.arange(len(info.finger_geoms))

    def set_grip(self, forces_world: np.ndarray, balanced: bool) -> None:
        """Commanded grip: world forces (4, 3) -> components in the fingers' joint frames."""
        self.forces = np.einsum("ikc,ic->ik", self.info.frames, forces_world)  # (4, 3)
        self.balanced = bool(balanced)

    # -- helpers --
    def _warnings(self) -> int:
        return int(self.d.warning.number[self.warn_ids].sum())

    def _run(self, nstep: int) -> None:
        self.mj.mj_step(self.m, self.d, nstep)
        self.steps += nstep

    def _pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.d.xipos[self.body].copy(), self.d.xquat[self.body].copy()

    def _bad(self) -> bool:
        d = self.d
        # (math on 3-vectors and array methods: numpy's function wrappers cost more than
        # the arithmetic; same values as np.linalg.norm.)
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return True
        v = d.qvel[self.info.object_dof]
        # A free joint's linear velocity is the body frame origin's, its angular velocity is
        # in the body frame: the blow-up speed is the centre of mass's, or an object whose
        # mesh origin lies far from its com (a user's mesh at 1.5 m) reads a fast spin as a
        # blow-up (measured: 55 of 222 box trials went dropped -> unstable).
        ang = v[3:]
        body = self.body
        arm = d.xipos[body] - d.xpos[body]
        w = d.xmat[body].reshape(3, 3) @ ang
        lin = v[:3] + np.array([w[1] * arm[2] - w[2] * arm[1], w[2] * arm[0] - w[0] * arm[2],
                                w[0] * arm[1] - w[1] * arm[0]])
        return bool(math.sqrt(float(lin @ lin)) > self.c.max_speed_mps
                    or math.sqrt(float(ang @ ang)) > self.c.max_angular_speed_rad_s
                    or self._warnings() > 0)

    def _penetration(self) -> float:
        nc = self.d.ncon
        if nc == 0:
            return 0.0
        return float(max(0.0, -np.min(self.d.contact.dist[:nc])))

    def _tip_contacts(self):
        """Per fingertip: summed normal force (4,) N, force-weighted contact point and inward
        normal (4, 3) (zeros where a tip does not touch)."""
        mj, d = self.mj, self.d
        force = np.zeros(4)
        pos = np.zeros((4, 3))
        nrm = np.zeros((4, 3))
        f6 = np.zeros(6)
        tips = {int(g): i for i, g in enumerate(self.info.finger_geoms)}
        for k in range(d.ncon):
            con = d.contact[k]
            g1, g2 = int(con.geom1), int(con.geom2)
            i = tips.get(g1, tips.get(g2))
            if i is None:
                continue
            mj.mj_contactForce(self.m, d, k, f6)
            # frame[0:3] points from geom1 to geom2: into the object when the tip is geom1.
            n = np.array(con.frame[:3]) * (1.0 if g1 in tips else -1.0)
            force[i] += f6[0]
            pos[i] += f6[0] * con.pos
            nrm[i] += f6[0] * n
        touch = force > 0
        pos[touch] /= force[touch, None]
        norm = np.linalg.norm(nrm, axis=1)
        nrm[norm > 0] /= norm[norm > 0, None]
        return force, pos, nrm

    def finger_normal_forces(self) -> np.ndarray:
        """(4,) summed contact normal force of each fingertip on the object, N."""
        if self.sc.cone != "elliptic":
            return self._tip_contacts()[0]
        # Elliptic cones: a contact's first constraint row is its normal force (what
        # mj_contactForce copies), so the sum per tip needs no Python loop over contacts.
        d = self.d
        nc = d.ncon
        force = np.zeros(4)
        if nc == 0:
            return force
        geom = d.contact.geom[:nc]
        tip = self._tip_of_geom[geom]                     # (nc, 2): tip index or -1
        i = np.max(tip, axis=1)
        adr = d.contact.efc_address[:nc]
        touch = (i >= 0) & (adr >= 0)
        if np.any(touch):
            f = d.efc_force[adr[touch]]
            np.add.at(force, i[touch], f)
        return force

    def _tips_local(self) -> np.ndarray:
        """Fingertip centres (4, 3) in the object's body frame."""
        d = self.d
        rot = d.xmat[self.body].reshape(3, 3)
        return (d.xpos[self.info.finger_bodies] - d.xpos[self.body]) @ rot

    def _normal_ctrl(self, frac: float, depth: np.ndarray) -> np.ndarray:
        """Normal servo targets at approach fraction ``frac``: from -gap to depth."""
        gap = self.c.approach_gap_m
        return -gap + frac * (gap + depth)

    # -- phases --
    def settle(self, measured: tuple | None = None) -> dict:
        """Approach, squeeze, release, settle; save the state. Returns the settle record.

        measured: (com, rho, mu, external load or None) -> the grip is recomputed from the
        contacts at first touch.
        """
        mj, m, d, c, info = self.mj, self.m, self.d, self.c, self.info
        mj.mj_resetData(m, d)
        d.eq_active[info.weld] = 1
        # The hold carries the object's weight exactly (an applied force at the com), so
        # the soft weld does not sag under gravity (1-2 mm measured at weld_timeconst_s
        # 10 ms) and the tips meet the object where the grasp was planned.
        d.xfrc_applied[:] = 0.0
        d.xfrc_applied[self.body, :3] = -m.opt.gravity * float(m.body_mass[self.body])
        d.qpos[info.finger_qpos[:, 0]] = -c.approach_gap_m
        mj.mj_forward(m, d)
        com0, quat0 = self._pose()
        act_n = info.finger_actuators[:, 0]
        act_t = info.finger_actuators[:, 1:].ravel()
        chunk = c.check_every_steps
        n_app = max(1, int(round(c.approach_s / self.sc.timestep_s)))
        done = 0
        unstable = False
        depth = self.forces[:, 0] / self.kp_n                    # compliant normal targets
        while done < n_app:
            k = min(chunk, n_app - done)
            d.ctrl[act_n] = self._normal_ctrl((done + k) / n_app, depth)
            self._run(k)
            done += k
            if self._bad():
                unstable = True
                break
        if measured is not None and not unstable:
            # First touch: the LP on the contacts MuJoCo reports (object frame = world,
            # the object is still welded at its start pose).
            force, pos, nrm = self._tip_contacts()
            touch = force > 0
            p_meas = np.where(touch[:, None], pos, 0.0)
            n_meas = np.where(touch[:, None], -nrm, 0.0)     # outward
            if np.all(touch):
                fw, ok = model_grip(p_meas, n_meas, measured[0], measured[1], measured[2],
                                    c.grip_force_n, c, measured[3])
                self.set_grip(fw, ok)
                depth = self.forces[:, 0] / self.kp_n
        d.ctrl[act_n] = self._normal_ctrl(1.0, depth)
        offset = (self.forces[:, 1:] / self.kp_t).ravel()     # tangential targets
        # Squeeze: ramp the tangential targets during the first half (the tips stick by
        # friction, so the springs build the planned tangential forces), then hold.
        n_sq = int(round(c.squeeze_s / self.sc.timestep_s))
        n_ramp = max(1, n_sq // 2)
        done = 0
        n_fix = (3 * n_sq) // 4
        fixed = False
        while done < n_sq and not unstable:
            if done >= n_fix and not fixed:
                # Force feedback once, 3/4 into the squeeze: the tips sink into the soft
                # contact by ~0.3 mm, which costs kp_n * 0.3 mm of force; move each normal
                # target by the measured shortfall (a force-controlled gripper's outer loop).
                # Clamped to force_correction_max_m: it fixes a sub-mm sink, it must not
                # drive a tip that aims 1 cm off the surface into contact.
                err = self.forces[:, 0] - self.finger_normal_forces()
                step = np.clip(err / self.kp_n, -c.force_correction_max_m,
                               c.force_correction_max_m)
                d.ctrl[act_n] = d.ctrl[act_n] + step
                fixed = True
            k = min(chunk, n_sq - done, max(1, n_fix - done) if not fixed else chunk)
            d.ctrl[act_t] = offset * min(1.0, (done + k) / n_ramp)
            self._run(k)
            done += k
            unstable = self._bad()
        d.eq_active[info.weld] = 0  # release: from here the grasp alone holds the object
        d.xfrc_applied[:] = 0.0
        if not unstable:
            unstable = self._chunks(int(round(c.settle_s / self.sc.timestep_s)))
        com1, quat1 = self._pose()
        tr = float(np.linalg.norm(com1 - com0)) if not unstable else math.nan
        rot = _angle_deg(quat0, quat1) if not unstable else math.nan
        if unstable:
            forces = np.full(4, math.nan)
        else:
            forces, _, nrm = self._tip_contacts()
            # MuJoCo's contact normals vs the planned ones (rotated with the object).
            n_plan = info.frames[:, 0] @ d.xmat[self.body].reshape(3, 3).T
            ok = forces > 0
            if np.any(ok):
                cos = np.clip(np.sum(nrm[ok] * n_plan[ok], axis=1), -1, 1)
                self.normal_err_deg = float(np.degrees(np.arccos(cos)).max())
        tol_t = max(c.settle_translation_tol_m, c.settle_translation_tol_rho * self.rho)
        if unstable:
            status = "settle_unstable"
        elif np.any(forces > self.jam_n):
            status = "jammed"
        elif tr > tol_t or rot > c.settle_rotation_tol_deg:
            status = "settle_failed"
        elif np.any(forces < c.min_contact_force_ratio * self.forces[:, 0]):
            status = "no_contact"
        else:
            status = "settled"
        self.com_settled, self.quat_settled = com1, quat1
        self.tips_settled = self._tips_local()
        self.state = np.zeros(mj.mj_stateSize(m, self.state_spec))
        mj.mj_getState(m, d, self.state, self.state_spec)
        return {"status": status, "unstable": unstable, "settle_translation_m": tr,
                "settle_rotation_deg": rot, "grip_force_min_n": float(np.min(forces)),
                "grip_force_max_n": float(np.max(forces)), "grip_balanced": self.balanced,
                "contact_normal_error_deg": self.normal_err_deg}

    def _chunks(self, n: int) -> bool:
        """Step n steps in chunks; True when the state went bad."""
        chunk = self.c.check_every_steps
        done = 0
        while done < n:
            k = min(chunk, n - done)
            self._run(k)
            done += k
            if self._bad():
                return True
        return False

    def trial(self, direction: np.ndarray, magnitude: float, profile: str = "step") -> dict:
        """Restore the settled state and apply the disturbance along ``direction`` (unit,
        scaled wrench space) with ``profile``; ``magnitude`` is the step / shake amplitude
        (ignored by the ramp). Returns the trial's measurements; for the ramp also
        ``ramp_held`` (largest magnitude held) and ``ramp_break`` (NaN if none broke)."""
        mj, m, d, c = self.mj, self.m, self.d, self.c
        mj.mj_setState(m, d, self.state, self.state_spec)
        for w in self.warn_ids:
            d.warning[w].number = 0
        unit_w = scaled_wrench(direction, 1.0, c.grip_force_n, self.rho)
        dt = self.sc.timestep_s
        n_rise = 0
        if profile == "ramp":
            n = max(1, int(math.ceil(c.ramp_max / c.ramp_rate / dt)))
        else:
            n = max(1, int(round(c.window_s / dt)))
            if profile == "step":
                # The full magnitude is held for the whole window after the rise.
                # Smoothstep 3x^2 - 2x^3 over 1.5 m / rate: its peak rate is step_rise_rate
                # and its rate is continuous at the end (no ringing from a kink).
                n_rise = int(round(1.5 * magnitude / c.step_rise_rate / dt))
                n += n_rise
        chunk = c.check_every_steps if profile == "step" else c.profile_update_steps
        tol_t, tol_r, tol_s = c.translation_tol_m, c.rotation_tol_deg, c.slip_tol_m
        leave_t, leave_r = c.leave_factor * tol_t, c.leave_factor * tol_r
        max_t = max_r = max_pen = max_slip = max_f = 0.0
        unstable = left = jammed = broke = False
        held_mag, brk = 0.0, math.nan
        done = 0
        q0 = self.quat_settled
        n_plan = self.info.frames[:, 0]        # planned inward normals, object frame
        body, tip_bodies = self.body, self.info.finger_bodies
        com_s, tips_s = self.com_settled, self.tips_settled
        # Early exit (step trials under a load, after the rise): the outcome is decided once
        # no threshold still uncrossed can be reached in the rest of the window at
        # early_exit_safety x the fastest rate seen over the last two checks.
        quiet = c.early_exit and profile == "step" and magnitude > 0
        n_quiet = n_rise + int(round(c.early_exit_min_s / dt))
        thresholds = ((tol_t, leave_t), (tol_r, leave_r), (tol_s,))
        prev = None                            # (done, com, quat, slip) at the last check
        last_rates = None
        dof = self.info.object_dof
        d.xfrc_applied[:] = 0.0
        if profile == "step" and n_rise == 0:
            d.xfrc_applied[self.body] = magnitude * unit_w
        while done < n:
            k = min(chunk, n - done)
            if done < n_rise:
                # Step rise: a staircase of profile_update_steps (the value at the chunk's
                # midpoint), then constant.
                k = min(c.profile_update_steps, n_rise - done)
                x = min(1.0, (done + 0.5 * k) / n_rise)
                d.xfrc_applied[self.body] = magnitude * x * x * (3.0 - 2.0 * x) * unit_w
            elif profile == "step":
                d.xfrc_applied[self.body] = magnitude * unit_w
            if profile == "ramp":
                # Staircase of profile_update_steps: the value at the chunk's midpoint.
                mag_now = c.ramp_rate * (done + 0.5 * k) * dt
                d.xfrc_applied[self.body] = mag_now * unit_w
            elif profile == "shake":
                mag_now = magnitude * math.sin(2 * math.pi * c.shake_frequency_hz
                                               * (done + 0.5 * k) * dt)
                d.xfrc_applied[self.body] = mag_now * unit_w
            self._run(k)
            done += k
            # Pose and slip after every chunk (the ramp's break needs them); the costlier
            # checks (blow-up, tip forces, penetration) every check_every_steps and at the end.
            every = c.check_every_steps
            full = done >= n or (done // every) != ((done - k) // every)
            if full and self._bad():
                # An object already past the leave limits with a finite state and no MuJoCo
                # warning was thrown out of the grasp (fingers striking a fast-spinning box
                # eject it at > max_speed_mps): dropped, not a blow-up. Measured: the same
                # box grasps translated 1.5 m from the origin turned 48 of 222 'dropped'
                # trials 'unstable' (chaotic ejections crossing the speed limit by chance
                # within one check interval).
                dx = d.xipos[body] - com_s
                t = math.sqrt(float(dx @ dx))
                r = math.degrees(2.0 * math.acos(min(1.0, abs(float(q0 @ d.xquat[body])))))
                thrown = (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
                          and self._warnings() == 0 and math.isfinite(t) and math.isfinite(r)
                          and (t > leave_t or r > leave_r))
                if thrown:
                    max_t, max_r, left = max(max_t, t), max(max_r, r), True
                else:
                    unstable = True
                break
            # (The same arithmetic as np.linalg.norm, _angle_deg and _tips_local, written
            # with array methods: this runs every profile_update_steps steps, and numpy's
            # function wrappers cost as much as the five steps; benchmarks/shake.py.)
            dx = d.xipos[body] - com_s
            t = math.sqrt(float(dx @ dx))
            r = math.degrees(2.0 * math.acos(min(1.0, abs(float(q0 @ d.xquat[body])))))
            dl = (d.xpos[tip_bodies] - d.xpos[body]) @ d.xmat[body].reshape(3, 3) - tips_s
            slip = dl - (dl * n_plan).sum(axis=1, keepdims=True) * n_plan
            s = math.sqrt(float((slip * slip).sum(axis=1).max()))
            if not (math.isfinite(t) and math.isfinite(r) and math.isfinite(s)):
                unstable = True
                break
            max_t, max_r, max_slip = max(max_t, t), max(max_r, r), max(max_slip, s)
            if full:
                f = float(np.max(self.finger_normal_forces()))
                max_f = max(max_f, f)
                max_pen = max(max_pen, self._penetration())
                if f > self.jam_n:
                    jammed = True
                    break
            if profile == "ramp":
                if max_t >= tol_t or max_r >= tol_r or max_slip >= tol_s:
                    broke, brk = True, c.ramp_rate * done * dt
                    break
                held_mag = c.ramp_rate * done * dt
            if t > leave_t or r > leave_r:
                left = True
                break
            if quiet and full and done >= n_rise:
                com, quat = d.xipos[self.body].copy(), d.xquat[self.body].copy()
                if prev is not None and done < n:
                    span = (done - prev[0]) * dt
                    w = d.qvel[dof[3:]]
                    arm = float(np.linalg.norm(d.xipos[self.body] - d.xpos[self.body]))
                    rates = np.array([
                        max(float(np.linalg.norm(com - prev[1])) / span,
                            float(np.linalg.norm(d.qvel[dof[:3]])
                                  + np.linalg.norm(w) * arm)),
                        max(_angle_deg(prev[2], quat) / span,
                            math.degrees(float(np.linalg.norm(w)))),
                        float(np.sqrt(np.max(np.sum((slip - prev[3]) ** 2, axis=1)))) / span])
                    two = last_rates is not None
                    both = np.maximum(rates, last_rates) if two else rates
                    last_rates = rates
                    if two and done >= n_quiet:
                        reach = c.early_exit_safety * both * (n - done) * dt
                        now = (t, r, s)
                        top = (max_t, max_r, max_slip)
                        if all(top[i] >= thr or now[i] + reach[i] < thr
                               for i in range(3) for thr in thresholds[i]):
                            break
                prev = (done, com, quat, slip)
        d.xfrc_applied[self.body] = 0.0
        out = {"sim_steps": done, "ramp_held": held_mag if profile == "ramp" else math.nan,
               "ramp_break": brk}
        if profile == "ramp" and not (broke or unstable or jammed):
            out["ramp_held"] = c.ramp_max
        if unstable:
            out.update({"held": False, "translation_m": math.nan, "rotation_deg": math.nan,
                        "max_slip_m": math.nan, "max_tip_force_n": math.nan,
                        "max_penetration_m": math.nan, "unstable": True, "status": "unstable"})
            return out
        pose_ok = max_t < tol_t and max_r < tol_r
        held = pose_ok and max_slip < tol_s and not jammed
        if jammed:
            status = "jammed"
        elif held:
            status = "held"
        elif left:
            status = "dropped"
        else:
            status = "slipped" if pose_ok else "moved"
        out.update({"held": held, "translation_m": max_t, "rotation_deg": max_r,
                    "max_slip_m": max_slip, "max_tip_force_n": max_f,
                    "max_penetration_m": max_pen, "unstable": False, "status": status})
        return out


def _angle_deg(q0: np.ndarray, q1: np.ndarray) -> float:
    """Rotation angle between two unit quaternions (w, x, y, z), degrees, in [0, 180]."""
    dot = abs(float(np.dot(q0, q1)))
    return math.degrees(2.0 * math.acos(min(1.0, dot)))


def _sim_object(obj, scene: SceneConfig):
    """The object at the scene's density (same shape, mass scaled)."""
    if abs(obj.density - scene.density) <= 1e-12 * scene.density:
        return obj
    return obj.with_density(scene.density)


def _check_configs(scene, shake) -> None:
    if not isinstance(scene, SceneConfig):
        raise ConfigError(f"scene must be a SceneConfig, got {type(scene).__name__}")
    if not isinstance(shake, ShakeConfig):
        raise ConfigError(f"shake must be a ShakeConfig, got {type(shake).__name__}")
    shake.check_scene(scene)


def settle_grasp(obj, points, normals, scene: SceneConfig | None = None,
                 shake: ShakeConfig | None = None, decomposition=None, grasp_key: int = 0):
    """Build and settle one grasp -> ``(_Sim, settle record)``; record status "settled" or
    a grasp-level failure (``GRASP_STATUSES`` but ``geometry_mismatch``, checked by
    :func:`shake_grasps`). grasp_key seeds the noisy controller (the grasp_id)."""
    from harness.sim.scene import build_scene
    scene = SceneConfig() if scene is None else scene
    shake = ShakeConfig() if shake is None else shake
    _check_configs(scene, shake)
    sobj = _sim_object(obj, scene)
    model, info = build_scene(sobj, points, normals, scene, shake.grip_force_n, shake.finger,
                              decomposition)
    com, rho = np.asarray(sobj.center_mass, float), float(sobj.rho)
    # With gravity on, the model-based controllers also carry the weight (object frame =
    # world at t = 0, gravity -z): a hand that knows the object knows its mass.
    external = None
    if scene.gravity:
        external = np.r_[0.0, 0.0, -GRAVITY_MPS2 * float(sobj.mass), 0.0, 0.0, 0.0]
    forces, balanced = commanded_grip(shake.controller, points, normals, com, rho, scene.mu,
                                      shake, grasp_key, external)
    sim = _Sim(model, info, scene, shake, forces, balanced, rho)
    measured = (com, rho, scene.mu, external) if shake.controller == "measured" else None
    return sim, sim.settle(measured)


def _capacities(points, normals, com, rho, mu, dirs, scene, shake) -> dict[str, np.ndarray]:
    """Analytic capacity per direction in grip units (docs/protocol.md, "capacity").

    L1 (sum of normal forces <= 1) x 4: a compliant grip keeps the total normal force near
    4 x grip; Linf (each <= 1) x finger_force_limit_ratio: each finger's bound in grip
    units. A capacity left out of ``shake.capacities`` is NaN (the column stays).
    """
    from harness.analytic.capacity import circular_capacities, direction_capacity
    scale = {"l1": 4.0, "linf": scene.finger_force_limit_ratio}
    # the circular columns in one interior-point batch (both models share its set-up)
    circ = [model for name, (model, cone) in CAPACITY_COLUMNS.items()
            if cone == "circular" and name in shake.capacities]
    solved = (circular_capacities(np.asarray(points, float)[None], np.asarray(normals, float)[None],
                                  com, rho, mu, dirs, models=tuple(circ)) if circ else {})
    out = {}
    for name, (model, cone) in CAPACITY_COLUMNS.items():
        if name not in shake.capacities:
            out[f"capacity_{name}"] = np.full(len(dirs), math.nan)
            continue
        if cone == "circular":
            t = solved[model][0]
        else:
            t = direction_capacity(points, normals, com, rho, mu, dirs, model=model, cone=cone)
        out[f"capacity_{name}"] = scale[model] * np.asarray(t, float)
    return out


def shake_grasps(obj, grasps, scene: SceneConfig | None = None,
                 shake: ShakeConfig | None = None, decomposition=None):
    """Shake every grasp of ``grasps`` (a GraspSet on ``obj``) -> trial table (DataFrame).

    Rows per grasp: the zero-disturbance control (``direction = "none"``, ``control``
    True; if ``control_trial``), then per direction: one per magnitude (fixed mode), one
    per direction (bisect mode: ``magnitude`` = largest held, ``break_magnitude`` =
    smallest that broke, NaN if none up to ``bisect_max``; ramp profile: the same from one
    trial, up to ``ramp_max``). Gravity directions take the object's weight as their one
    magnitude. Columns: ``TRIAL_COLUMNS``. A grasp that does not settle (``settled`` False)
    gets rows with ``held=False``, its grasp-level status and NaN measurements (not
    simulated). Deterministic: the same inputs give the same table.
    """
    import pandas as pd

    scene = SceneConfig() if scene is None else scene
    shake = ShakeConfig() if shake is None else shake
    _check_configs(scene, shake)
    sobj = _sim_object(obj, scene)
    if decomposition is None:
        from harness.geometry.decomposition import decompose
        decomposition = decompose(obj)
    from harness.sim.scene import object_parts
    planes = part_planes(object_parts(obj, decomposition))
    rho = float(sobj.rho)
    com = np.asarray(sobj.center_mass, float)
    weight = float(sobj.mass) * GRAVITY_MPS2 / shake.grip_force_n        # grip units
    # CoACD's errors grow with the object: the distance limit is relative past ~10 cm
    geo_tol_m = max(shake.geometry_tol_m, shake.geometry_tol_rho * rho)
    rows: list[dict] = []
    for g in range(len(grasps)):
        gid = int(grasps.grasp_ids[g])
        pts, nrm = grasps.points[g], grasps.normals[g]
        dirs, labels = disturbance_directions(shake, gid)
        # capacities one grasp at a time (one interior-point batch per grasp): a grasp's
        # values then do not depend on which other grasps are shaken with it (--limit,
        # task splits), which a batch over all grasps would not promise
        caps = _capacities(pts, nrm, com, rho, scene.mu, dirs, scene, shake)
        dist, ang = geometry_agreement(pts, nrm, planes)
        i_d = int(np.argmax(np.abs(dist)))
        base = {"grasp_id": gid, "controller": shake.controller, "finger": shake.finger,
                "profile": shake.profile, "geometry_distance_m": float(dist[i_d]),
                "geometry_angle_deg": float(np.max(ang))}
        if np.max(np.abs(dist)) > geo_tol_m or np.max(ang) > shake.geometry_tol_deg:
            rec = {"status": "geometry_mismatch", "unstable": False,
                   "settle_translation_m": math.nan, "settle_rotation_deg": math.nan,
                   "grip_force_min_n": math.nan, "grip_force_max_n": math.nan,
                   "grip_balanced": False, "contact_normal_error_deg": math.nan}
            sim = None
        else:
            # (A scene that cannot compile raises SimulationError: that is the object's
            # fault, not the grasp's; every grasp-level failure becomes a status instead.)
            sim, rec = settle_grasp(sobj, pts, nrm, scene, shake, decomposition, gid)
        failed = rec["status"] != "settled"
        base.update({k: rec[k] for k in ("settle_translation_m", "settle_rotation_deg",
                                         "grip_force_min_n", "grip_force_max_n",
                                         "grip_balanced", "contact_normal_error_deg")})
        base["settled"] = not failed
        did = 0

        def add(label, u, mag, res, brk, cap_row, control=False, base=base, caps=caps):
            nonlocal did
            row = dict(base)
            w = scaled_wrench(u, mag, shake.grip_force_n, rho)
            row.update({"disturbance_id": did, "direction": label, "control": control,
                        "fx": w[0], "fy": w[1], "fz": w[2], "tx": w[3], "ty": w[4],
                        "tz": w[5], "magnitude": float(mag), "break_magnitude": brk})
            row.update({k: (v[cap_row] if cap_row is not None else math.nan)
                        for k, v in caps.items()})
            row.update({k: res[k] for k in _RESULT_KEYS})
            rows.append(row)
            did += 1

        if shake.control_trial:
            res = _not_run(rec) if failed else sim.trial(np.zeros(6), 0.0, "step")
            add(CONTROL_LABEL, np.zeros(6), 0.0, res, math.nan, None, control=True)
        for di, u in enumerate(dirs):
            grav = labels[di] in GRAVITY_LABELS
            if failed:
                mags = (weight,) if grav else (shake.magnitudes if shake.mode == "fixed"
                                               and shake.profile != "ramp" else (0.0,))
                for mag in mags:
                    add(labels[di], u, mag, _not_run(rec), math.nan, di)
                continue
            if grav:
                add(labels[di], u, weight, sim.trial(u, weight, shake.profile), math.nan, di)
            elif shake.profile == "ramp":
                res = sim.trial(u, 0.0, "ramp")
                add(labels[di], u, res["ramp_held"], res, res["ramp_break"], di)
            elif shake.mode == "fixed":
                for mag in shake.magnitudes:
                    add(labels[di], u, mag, sim.trial(u, mag, shake.profile), math.nan, di)
            else:
                steps0 = sim.steps
                lo, hi, res_lo, res_hi = _bisect(sim, u, shake)
                # Measurements of the largest held trial (of the breaking one if none held).
                res = dict(res_hi if res_lo is None else res_lo)
                res["held"] = res_lo is not None
                res["status"] = "held" if res_hi is None else res_hi["status"]
                res["unstable"] = res_hi is not None and res_hi["unstable"]
                res["sim_steps"] = sim.steps - steps0   # all trials of this bisection
                add(labels[di], u, lo, res, math.nan if res_hi is None else hi, di)
    df = pd.DataFrame(rows, columns=TRIAL_COLUMNS)
    return df.astype({"held": bool, "unstable": bool, "grip_balanced": bool, "control": bool,
                      "settled": bool})


_RESULT_KEYS = ("held", "translation_m", "rotation_deg", "max_slip_m", "max_tip_force_n",
                "max_penetration_m", "unstable", "status", "sim_steps")


def _bisect(sim: _Sim, u: np.ndarray, shake: ShakeConfig):
    """Largest held magnitude in [0, bisect_max] along u -> (lo, hi, res_lo, res_hi)."""
    prof = shake.profile
    res = sim.trial(u, shake.bisect_max, prof)
    if res["held"]:
        return shake.bisect_max, math.nan, res, None
    lo, hi, res_lo, res_hi = 0.0, shake.bisect_max, None, res
    for _ in range(shake.bisect_iters):
        mid = 0.5 * (lo + hi)
        r = sim.trial(u, mid, prof)
        if r["held"]:
            lo, res_lo = mid, r
        else:
            hi, res_hi = mid, r
    return lo, hi, res_lo, res_hi


def _not_run(rec: dict) -> dict:
    return {"held": False, "translation_m": math.nan, "rotation_deg": math.nan,
            "max_slip_m": math.nan, "max_tip_force_n": math.nan,
            "max_penetration_m": math.nan, "unstable": bool(rec["unstable"]),
            "status": rec["status"], "sim_steps": 0}
