"""Disturbances: unit directions in the rho-scaled wrench space and their physical wrenches.

Disturbances live in the rho-scaled wrench space of the metrics (``w = (f, tau / rho)``,
rho = the object's largest vertex distance from its centre of mass, as in
harness.analytic.wrench): a unit direction ``u = (u_f, u_t)`` at relative
magnitude ``m`` is the wrench ``m * grip_force_n * (u_f, rho * u_t)`` (N, N m), so
magnitudes are in units of one fingertip's grip force (docs/protocol.md, "Disturbance
wrenches").
"""

from __future__ import annotations

import numpy as np

from harness.sim.protocol import ShakeConfig, parse_directions

AXIS_LABELS = ("+fx", "-fx", "+fy", "-fy", "+fz", "-fz", "+tx", "-tx", "+ty", "-ty", "+tz", "-tz")
GRAVITY_LABELS = ("+gx", "-gx", "+gy", "-gy", "+gz", "-gz")


def disturbance_directions(shake: ShakeConfig, grasp_id: int) -> tuple[np.ndarray, list[str]]:
    """Unit directions (D, 6) in the rho-scaled wrench space and their labels.

    Axes first (``AXIS_LABELS`` order), then K random unit 6-vectors drawn from a Generator
    seeded by ``SeedSequence([shake.seed, grasp_id])`` (independent of worker count/order),
    then the six gravity directions (``GRAVITY_LABELS``: force axes, magnitude = the
    object's weight, DexGraspNet's test).
    """
    use_axes, k, grav = parse_directions(shake.disturbance.directions)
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
