"""The shake protocol's config: disturbances, trial phases, tolerances, grip controller.

``ShakeConfig`` holds what is done to a grasp (the scene and the hand it is done with are
``SceneConfig`` and its ``HandConfig``). Values and their reasons: docs/protocol.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.core import validate
from harness.core.errors import ConfigError
from harness.sim.controllers import CONTROLLERS
from harness.sim.profiles import PROFILES as _PROFILE_REGISTRY
from harness.sim.scene import SceneConfig

MODES = ("fixed", "bisect")
# capacity name -> (budget model, cone) of harness.analytic.capacity.direction_capacity
CAPACITY_COLUMNS = {"l1": ("l1", "linear"), "linf": ("linf", "linear"),
                    "l1_circ": ("l1", "circular"), "linf_circ": ("linf", "circular"),
                    # soft fingers (harness.analytic.soft_finger) at the scene's torsion_m
                    "l1_soft": ("l1", "soft")}
# ShakeConfig fields of the [disturbances] TOML section; the rest are [simulation].
DISTURBANCE_FIELDS = ("magnitudes", "directions", "mode", "profile", "bisect_max",
                      "bisect_iters", "ramp_rate", "ramp_max", "shake_frequency_hz",
                      "control_trial", "step_rise_rate", "g_multiples", "g_max", "g_iters",
                      "g_rise_rate", "shake_amplitude_g")
# More random directions than this per grasp is a typo, not an experiment: each costs a
# trial per magnitude, and at the step-trial throughput of docs/protocol.md ("Throughput")
# a thousand of them already take seconds of a core per grasp.
MAX_RANDOM_DIRECTIONS = 1000


def parse_directions(spec: str) -> tuple[bool, int, bool]:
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


def _flag(obj, name: str) -> None:
    """A true / false field (numpy booleans accepted and turned into bool)."""
    value = getattr(obj, name)
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"{name} = {value!r} must be true or false")
    object.__setattr__(obj, name, bool(value))


def _positive(obj, name: str, hi: float) -> None:
    """A number in (0, hi]: the protocol's durations, tolerances and limits."""
    validate.real(obj, name, 0.0, hi, lo_open=True)


@dataclass(frozen=True)
class ShakeConfig:
    """The shake protocol (the scene and hand are ``SceneConfig``). Reasons: docs/protocol.md."""

    controller: str = "oracle"           # CONTROLLERS: what the grip is computed from
    profile: str = "step"                # a name of harness.sim.profiles.PROFILES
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
    # need an interior-point solve per grasp x direction (docs/protocol.md, "Capacity
    # columns"), so a sweep may leave them out (their columns are then NaN)
    capacities: tuple[str, ...] = ("l1", "linf", "l1_circ", "linf_circ")
    window_s: float = 1.0                # step / shake disturbance duration
    approach_s: float = 0.1
    squeeze_s: float = 0.2
    settle_s: float = 0.4                # long enough for the residual settling (docs)
    approach_gap_m: float = 0.005        # fingertips start this far outside the surface
    translation_tol_m: float = 0.01      # held: com moved less than this ...
    rotation_tol_deg: float = 10.0       # ... rotated less than this ...
    slip_tol_m: float = 0.005            # ... and no fingertip slid further than this
    settle_translation_tol_m: float = 0.001   # settle: larger of this and ...
    settle_translation_tol_rho: float = 0.05  # ... this x rho (sag grows with size: docs)
    settle_rotation_tol_deg: float = 3.0     # margin over planned grasps' settling (docs)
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
    # Answers in physical units (harness.sim.gravity_multiple; docs/protocol.md, "Answers
    # in physical units"): per grasp and axis the largest multiple of the weight held
    # (bisection of steps rising at g_rise_rate grip/s on [0, g_max] g, g_iters halvings),
    # and a shake of shake_amplitude_g g at shake_frequency_hz (0: off)
    g_multiples: bool = False
    g_max: float = 8.0
    g_iters: int = 7
    g_rise_rate: float = 0.5
    shake_amplitude_g: float = 0.0
    # Execution noise (harness.sim.execution; docs/protocol.md, "Execution noise"): σ of
    # each tip's landing point along the surface (per tangent axis), of each finger's
    # approach tilt (per tangent axis), and of the object's pose relative to the hand (one
    # rigid error per execution: translation per axis, rotation per axis about the com);
    # executions: K executions per grasp. All 0 and K = 1: the plain protocol's trials, bitwise.
    execution_noise_position_m: float = 0.0
    execution_noise_approach_deg: float = 0.0
    execution_noise_pose_m: float = 0.0
    execution_noise_pose_deg: float = 0.0
    executions: int = 1

    def __post_init__(self) -> None:
        self._check_disturbances()
        self._check_g()
        self._check_trials()
        self._check_grip()
        validate.real(self, "leave_factor", 1.0, 100.0)
        validate.integer(self, "check_every_steps", 1, 100000)
        _positive(self, "max_speed_mps", 1e6)
        _positive(self, "max_angular_speed_rad_s", 1e8)
        validate.integer(self, "seed", 0, 2**63 - 1)
        self._check_execution()

    def _check_disturbances(self) -> None:
        """The controller, profile, magnitudes, directions and mode (the [disturbances])."""
        validate.choice(self, "controller", CONTROLLERS)
        validate.choice(self, "profile", tuple(_PROFILE_REGISTRY))  # the live registry
        mags = self.magnitudes
        try:
            mags = tuple(float(m) for m in (mags if isinstance(mags, (tuple, list)) else ()))
        except (TypeError, ValueError):
            raise ConfigError(f"magnitudes must be numbers, got {self.magnitudes!r}") from None
        if not mags or not all(math.isfinite(m) and m >= 0 for m in mags):
            raise ConfigError(f"magnitudes = {self.magnitudes!r}: give one or more finite "
                              "numbers >= 0 (relative to the grip force), e.g. 0.25 0.5 1")
        object.__setattr__(self, "magnitudes", mags)
        parse_directions(self.directions)
        validate.choice(self, "mode", MODES)
        refusal = _PROFILE_REGISTRY[self.profile].bisect_refusal
        if refusal and self.mode == "bisect":
            raise ConfigError(f"mode = 'bisect' does not apply to profile = "
                              f"'{self.profile}' ({refusal}); use mode = 'fixed'")
        _positive(self, "bisect_max", 1e6)
        validate.integer(self, "bisect_iters", 1, 30)
        _positive(self, "ramp_rate", 1e4)
        _positive(self, "ramp_max", 1e6)
        _positive(self, "shake_frequency_hz", 1e3)
        validate.integer(self, "profile_update_steps", 1, 10000)
        if not (isinstance(self.step_rise_rate, (int, float)) and self.step_rise_rate == math.inf):
            _positive(self, "step_rise_rate", 1e6)
        object.__setattr__(self, "step_rise_rate", float(self.step_rise_rate))
        _flag(self, "control_trial")

    def _check_trials(self) -> None:
        """Early exit, capacity columns, phase durations and the tolerances."""
        _flag(self, "early_exit")
        validate.real(self, "early_exit_min_s", 0.0, 60.0)
        validate.real(self, "early_exit_safety", 1.0, 1e6)
        caps = tuple(self.capacities)
        bad = [c for c in caps if c not in CAPACITY_COLUMNS]
        if bad or len(set(caps)) != len(caps):
            raise ConfigError(f"capacities = {self.capacities!r}: give distinct names out of "
                              f"{', '.join(CAPACITY_COLUMNS)} (or none)")
        object.__setattr__(self, "capacities", caps)
        _positive(self, "window_s", 60.0)
        _positive(self, "approach_s", 10.0)
        _positive(self, "squeeze_s", 10.0)
        _positive(self, "settle_s", 10.0)
        _positive(self, "approach_gap_m", 0.1)
        _positive(self, "translation_tol_m", 1.0)
        _positive(self, "rotation_tol_deg", 180.0)
        _positive(self, "slip_tol_m", 1.0)
        _positive(self, "settle_translation_tol_m", 1.0)
        validate.real(self, "settle_translation_tol_rho", 0.0, 1.0)
        _positive(self, "settle_rotation_tol_deg", 180.0)
        _positive(self, "geometry_tol_m", 1.0)
        validate.real(self, "geometry_tol_rho", 0.0, 1.0)
        _positive(self, "geometry_tol_deg", 180.0)
        validate.real(self, "jam_force_ratio", 1.0, 1e6, lo_open=True)

    def _check_grip(self) -> None:
        """The balanced grip's friction use and bounds, the correction, the noise σ's."""
        validate.real(self, "friction_use", 0.0, 1.0, lo_open=True, hi_open=True)
        if self.friction_use_fallback != 0:
            validate.real(self, "friction_use_fallback", self.friction_use, 1.0,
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
        validate.real(self, "force_correction_max_m", 0.0, 0.01)
        validate.real(self, "min_contact_force_ratio", 0.0, 1.0)
        for name in ("noise_position_m", "noise_normal_deg", "noise_mu", "noise_com_m"):
            validate.real(self, name, 0.0, 90.0 if name == "noise_normal_deg" else 1.0)

    def _check_g(self) -> None:
        """The gravity multiple's bracket, halvings and rise rate; the shake's amplitude."""
        _flag(self, "g_multiples")
        _positive(self, "g_max", 1e4)
        validate.integer(self, "g_iters", 1, 30)
        _positive(self, "g_rise_rate", 1e4)
        validate.real(self, "shake_amplitude_g", 0.0, 1e4)
    def _check_execution(self) -> None:
        """The execution-noise σ's (a centimetre / 30 degrees is a missed grasp, not
        noise) and the executions per grasp."""
        for name in ("execution_noise_position_m", "execution_noise_pose_m"):
            validate.real(self, name, 0.0, 0.01)
        for name in ("execution_noise_approach_deg", "execution_noise_pose_deg"):
            validate.real(self, name, 0.0, 30.0)
        validate.integer(self, "executions", 1, 1000)

    @property
    def noise_sigmas(self) -> tuple[float, float, float, float]:
        """(position m, normal deg, mu, com m) of the noisy controller."""
        return (self.noise_position_m, self.noise_normal_deg, self.noise_mu, self.noise_com_m)

    def check_executions(self) -> None:
        """K > 1 executions need some execution noise: with every σ 0 they are K identical
        runs of the same trials (the answer of one, at K times the cost), so a sweep or
        `harness shake` given that is refused, naming the keys (the library allows it:
        the σ = 0 executions are the plain trials bitwise, a tested invariant)."""
        sigmas = ("execution_noise_position_m", "execution_noise_approach_deg",
                  "execution_noise_pose_m", "execution_noise_pose_deg")
        if self.executions > 1 and not any(getattr(self, n) for n in sigmas):
            raise ConfigError(f"executions = {self.executions} with every execution-noise σ "
                              f"0 ({', '.join(sigmas)}) runs {self.executions} identical "
                              "executions; set a σ, or executions = 1")

    def check_scene(self, scene: SceneConfig) -> None:
        """Cross-checks between the protocol and the scene's hand (named fields)."""
        limit = scene.hand.finger_force_limit_ratio
        if self.grip_force_bounds[1] > limit:
            raise ConfigError(f"grip_force_bounds = {self.grip_force_bounds}: hi must be <= "
                              f"finger_force_limit_ratio ({limit})")
        from harness.sim.gravity_multiple import check_scene
        check_scene(self, scene)
