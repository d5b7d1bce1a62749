"""Grip controllers: which contact model the commanded grip forces are computed from.

What the simulation borrows from the analytic model is named and varied (docs/protocol.md,
"Controllers"): the balanced grip (harness.analytic.grip.grip_forces) needs a contact model --
points, normals, centre of mass and mu -- and each controller feeds it a different one.

* ``oracle``: the planned model (the best case: a hand that knows the object exactly);
* ``noisy``: the planned model perturbed per grasp (position, normal, mu and com errors with
  the σ's of ``ShakeConfig``; seeded by (seed, grasp key)); σ = 0 is ``oracle`` bitwise;
* ``measured``: the contacts MuJoCo reports at first touch (positions and normals of the
  actual tip-part contacts), as a hand with tactile sensing would (computed in the shake);
* ``equal``: equal normal forces, no tangential command (the simplest hand).
"""

from __future__ import annotations

import numpy as np

from harness.analytic.grip import contact_frames, grip_forces

CONTROLLERS = ("oracle", "noisy", "measured", "equal")
# SeedSequence tag of the noisy controller's stream (disturbance directions use none).
_NOISE_STREAM = 9001


def perturbed_model(points, normals, com, mu: float, sigmas: tuple[float, float, float, float],
                    seed: int, grasp_key: int):
    """The planned model with estimation errors -> (points, normals, com, mu).

    sigmas = (position_m, normal_deg, mu, com_m): Gaussian position error per coordinate,
    the normal tilted by |N(0, σ)| degrees about a uniformly random tangent axis, mu + N(0, σ)
    (kept >= 1 % of mu), com + N(0, σ) per coordinate. Generator from
    ``SeedSequence([seed, grasp_key, _NOISE_STREAM])``. A σ of 0 leaves its quantity
    untouched (bitwise), so all-zero σ's reproduce the oracle exactly.
    """
    s_p, s_n, s_mu, s_c = (float(s) for s in sigmas)
    rng = np.random.default_rng(np.random.SeedSequence(
        [int(seed), int(grasp_key) % (2**63), _NOISE_STREAM]))
    # Draw every stream whatever the σ's, so one σ does not change another's draws.
    dp = rng.standard_normal((4, 3))
    tilt = np.abs(rng.standard_normal(4))
    axis_angle = rng.uniform(0, 2 * np.pi, 4)
    dmu = rng.standard_normal()
    dc = rng.standard_normal(3)
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    c = np.asarray(com, float)
    if s_p > 0:
        p = p + s_p * dp
    if s_n > 0:
        fr = contact_frames(n)                       # rows n_in, t1, t2
        ang = np.radians(s_n) * tilt
        tang = np.cos(axis_angle)[:, None] * fr[:, 1] + np.sin(axis_angle)[:, None] * fr[:, 2]
        n = np.cos(ang)[:, None] * n + np.sin(ang)[:, None] * tang   # rotated, still unit
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
    if s_mu > 0:
        mu = max(0.01 * mu, mu + s_mu * dmu)
    if s_c > 0:
        c = c + s_c * dc
    return p, n, c, float(mu)


def world_forces(forces_local: np.ndarray, normals) -> np.ndarray:
    """(4, 3) forces in the contact frames of ``normals`` -> (4, 3) world (object) frame."""
    return np.einsum("ik,ikc->ic", forces_local, contact_frames(normals))


def model_grip(points, normals, com, rho: float, mu: float, grip_force_n: float, grip,
               external=None) -> tuple[np.ndarray, bool]:
    """Balanced grip on a given contact model -> (world forces (4, 3) N, balanced).

    grip: the protocol's ControllerConfig (friction use, its fallback, the force bounds).
    external: (6,) known load (N, N m about com) the grip carries too (the weight)."""
    f, ok = grip_forces(points, normals, com, rho, grip_force_n, mu, grip.friction_use,
                        grip.grip_force_bounds, external=external)
    fallback = grip.friction_use_fallback
    if not ok and fallback > grip.friction_use:
        # A grasp whose internal forces need more than friction_use of the cones (a small
        # eps: the set of balanced internal forces is thin) gets a grip with a smaller
        # margin instead of the unbalanced equal squeeze, which would push it out of the
        # hand before any disturbance; every grasp balanced at friction_use keeps its grip.
        f, ok = grip_forces(points, normals, com, rho, grip_force_n, mu, fallback,
                            grip.grip_force_bounds, external=external)
    return world_forces(f, normals), ok


def commanded_grip(grip, points, normals, com, rho: float, mu: float,
                   grip_force_n: float, seed: int, grasp_key: int,
                   external=None) -> tuple[np.ndarray, bool]:
    """The grip ``grip.controller`` commands before touching -> (world forces (4, 3) N,
    balanced). grip: the protocol's ControllerConfig; seed, grasp_key: the noisy
    controller's stream (the protocol's seed, the grasp's key).

    ``measured`` starts like ``equal`` (the shake replaces it at first touch). ``balanced``
    for ``equal``: whether equal normal forces happen to be in equilibrium. external: the
    known load (the weight when gravity is on) that the model-based controllers (oracle,
    noisy, measured) carry in their LP; ``equal`` ignores it (the simplest hand).
    grip_force_n: the hand's mean normal force per fingertip, N.
    """
    g = grip_force_n
    if grip.controller in ("equal", "measured"):
        n_in = -np.asarray(normals, float)
        f = g * n_in
        r = np.asarray(points, float) - np.asarray(com, float)
        net = np.r_[f.sum(0), np.cross(r, f).sum(0) / rho]
        return f, bool(np.linalg.norm(net) <= 1e-9 * g)
    if grip.controller == "noisy":
        points, normals, com, mu = perturbed_model(points, normals, com, mu,
                                                   grip.noise_sigmas, seed, grasp_key)
    return model_grip(points, normals, com, rho, mu, g, grip, external)
