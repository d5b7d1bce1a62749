"""Hand: the four fingertips' grip force, finger model, body and servo gains.

Every stiffness and force limit scales with the grip force (normal: ``grip_force_n /
squeeze_depth_m``, tangential: ``tangent_stiffness_ratio`` x that, limit:
``finger_force_limit_ratio`` x grip), so every displacement under a disturbance given in
grip units is the same at any grip force. Values and their reasons: docs/protocol.md.

Finger models (``FINGERS``):

* ``compliant``: the normal servo's target lies ``squeeze_depth_m`` inside the surface, so
  its steady force is the grip force; a compliant set of springs keeps the *sum* of the
  normal forces (the eps_L1 model) and yields to the tolerance first.
* ``force``: the normal servo is ``force_finger_stiffness_ratio`` x stiffer (its target
  that much shallower) and bounded by the per-finger limit, so each finger holds its place
  until its own bound is reached (the model behind eps_Linf).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from harness.core.errors import ConfigError
from harness.core.params import check, param

FINGERS = ("compliant", "force")
# The largest servo omega*dt accepted: position-servo stiffness is integrated explicitly
# (implicitfast makes only the damping implicit), and the symplectic limit is 2.
MAX_SERVO_OMEGA_DT = 1.5


@dataclass(frozen=True)
class HandConfig:
    """The fingertips and their servos (the ``[simulation]`` keys of the same names).

    grip_force_n: mean commanded normal force per fingertip, N. finger: one of ``FINGERS``.
    fingertip_radius_m: sphere radius, m. finger_mass_kg: mass of each fingertip body, kg.
    squeeze_depth_m: depth of the compliant normal target inside the surface, m.
    tangent_stiffness_ratio: tangential / compliant normal stiffness. finger_damping_ratio:
    joint damping as a fraction of critical (2 sqrt(kp m)). finger_force_limit_ratio:
    per-finger servo force limit, x grip. force_finger_stiffness_ratio: the force finger's
    normal stiffness, x the compliant one.
    """

    SECTION = "simulation"
    grip_force_n: float = param(10.0, "mean normal force per fingertip", unit="N", lo=0.0,
                                hi=1000.0, lo_open=True, flag="--grip-force")
    finger: str = param("compliant", "finger model", choices=FINGERS)
    fingertip_radius_m: float = param(0.005, "fingertip sphere radius", unit="m", lo=0.0,
                                      hi=0.05, lo_open=True)
    finger_mass_kg: float = param(0.05, "mass of each fingertip body", unit="kg", lo=0.0,
                                  hi=100.0, lo_open=True)
    squeeze_depth_m: float = param(0.01, "depth of the compliant normal target inside the "
                                   "surface", unit="m", lo=0.0, hi=0.1, lo_open=True)
    tangent_stiffness_ratio: float = param(3.0, "tangential / compliant normal stiffness",
                                           lo=0.0, hi=100.0, lo_open=True)
    finger_damping_ratio: float = param(1.0, "joint damping, fraction of critical", lo=0.0,
                                        hi=100.0)
    finger_force_limit_ratio: float = param(3.0, "per-finger servo force limit",
                                            unit="x grip", lo=1.0, hi=1000.0, lo_open=True)
    force_finger_stiffness_ratio: float = param(8.0, "the force finger's normal stiffness, "
                                                "x the compliant one", lo=1.0, hi=1000.0)

    def __post_init__(self) -> None:
        check(self)

    @property
    def compliant_kp_n_per_m(self) -> float:
        """Normal stiffness of the compliant finger, N/m: the grip at ``squeeze_depth_m``."""
        return self.grip_force_n / self.squeeze_depth_m

    @property
    def kp_normal_n_per_m(self) -> float:
        """Normal servo stiffness of this hand's finger model, N/m."""
        kp = self.compliant_kp_n_per_m
        return kp * self.force_finger_stiffness_ratio if self.finger == "force" else kp

    @property
    def kp_tangent_n_per_m(self) -> float:
        """Tangential servo stiffness (both finger models), N/m."""
        return self.tangent_stiffness_ratio * self.compliant_kp_n_per_m

    @property
    def force_limit_n(self) -> float:
        """Per-finger force limit (every servo axis, and the force finger's cap), N."""
        return self.finger_force_limit_ratio * self.grip_force_n

    def damping_n_s_per_m(self, kp_n_per_m: float) -> float:
        """Joint damping of a servo of stiffness ``kp_n_per_m`` (N/m), N s/m."""
        return self.finger_damping_ratio * 2.0 * math.sqrt(kp_n_per_m * self.finger_mass_kg)

    def check_servo(self, timestep_s: float) -> None:
        """Refuse servo stiffnesses the explicit integration cannot carry at ``timestep_s``.

        omega dt = sqrt(kp / m) dt of the stiffest servo (the force finger's normal one, or
        the tangential ones) must stay below ``MAX_SERVO_OMEGA_DT``; the force finger's is
        checked whatever the finger model, so a config valid for one model is valid for both.
        """
        kp = max(self.compliant_kp_n_per_m * self.force_finger_stiffness_ratio,
                 self.kp_tangent_n_per_m)
        wdt = math.sqrt(kp / self.finger_mass_kg) * timestep_s
        if wdt > MAX_SERVO_OMEGA_DT:
            raise ConfigError(f"squeeze_depth_m = {self.squeeze_depth_m} with "
                              f"tangent_stiffness_ratio = {self.tangent_stiffness_ratio}, "
                              f"finger_mass_kg = {self.finger_mass_kg} and timestep_s = "
                              f"{timestep_s} gives a servo omega*dt = {wdt:.2f} > "
                              f"{MAX_SERVO_OMEGA_DT} at grip {self.grip_force_n} N "
                              "(unstable); raise the finger mass or the squeeze depth, or "
                              "lower force_finger_stiffness_ratio, the grip or the timestep")
