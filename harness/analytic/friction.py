"""Friction-cone linearisation (hard finger with Coulomb friction).

Edge j of contact i: ``f_j = n_in + mu (cos t_j t1 + sin t_j t2)``, t_j = 2 pi j / m,
with unit normal component (the GraspIt!/Dex-Net convention: an inscribed polygon, so
the linearised cone lies inside the circular one and epsilon is under-estimated).
"""

from __future__ import annotations

import numpy as np

from harness.core import defaults
from harness.core.errors import HarnessError


def check_mu(mu: float) -> float:
    mu = float(mu)
    if not (np.isfinite(mu) and mu >= 0):
        raise HarnessError(f"friction coefficient mu must be a finite number >= 0, got {mu}")
    return mu


def half_angle_deg(mu: float) -> float:
    """Friction-cone half-angle atan(mu), degrees."""
    return float(np.degrees(np.arctan(mu)))


def mu_from_half_angle_deg(angle_deg: float) -> float:
    """Coulomb coefficient for a cone half-angle (Watcharawisetkul's 10 deg -> mu = 0.176)."""
    if not 0 < angle_deg < 90:
        raise HarnessError(f"friction half-angle must be in (0, 90) degrees, got {angle_deg}")
    return float(np.tan(np.radians(angle_deg)))


def tangent_frames(normals: np.ndarray,
                   toward: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (t1, t2) per unit normal, right-handed with the normal, (..., 3).

    ``toward`` (..., 3), optional: t1 is its projection on the tangent plane. Passing a
    direction fixed to the object (e.g. contact -> centroid of the contacts) makes the
    linearised cone turn with the object, so epsilon is invariant under rigid motions.
    Where it is absent or (nearly) parallel to the normal, the world axis least aligned
    with the normal is projected instead (deterministic, but tied to the world frame).
    """
    n = np.asarray(normals, dtype=float)
    helper = np.zeros_like(n)
    k = np.argmin(np.abs(n), axis=-1)
    np.put_along_axis(helper, k[..., None], 1.0, axis=-1)
    t1 = np.cross(np.cross(n, helper), n)  # helper projected on the tangent plane
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    if toward is not None:
        d = np.broadcast_to(np.asarray(toward, dtype=float), n.shape)
        proj = d - np.sum(d * n, axis=-1, keepdims=True) * n
        size = np.linalg.norm(proj, axis=-1, keepdims=True)
        ok = size > 1e-6 * np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
        t1 = np.where(ok, proj / np.where(ok, size, 1.0), t1)
    t2 = np.cross(n, t1)
    return t1, t2


def cone_edges(normals_out: np.ndarray, mu: float, m: int = defaults.CONE_EDGES,
               circumscribed: bool = False, toward: np.ndarray | None = None) -> np.ndarray:
    """Linearised friction-cone edges for outward normals (..., 3) -> (..., m, 3).

    Edges point into the object (they are forces the finger applies) and have unit
    normal component. ``circumscribed=True`` uses mu / cos(pi/m), whose polygon
    contains the circular cone (an upper bound on epsilon). ``toward``: see
    :func:`tangent_frames` (where the first edge leans).
    """
    mu = check_mu(mu)
    m = int(m)
    if m < 3:
        raise HarnessError(f"a linearised friction cone needs m >= 3 edges, got {m}")
    n_in = -np.asarray(normals_out, dtype=float)
    t1, t2 = tangent_frames(n_in, toward)
    r = mu / np.cos(np.pi / m) if circumscribed else mu
    theta = 2.0 * np.pi * np.arange(m) / m
    c, s = np.cos(theta), np.sin(theta)
    return (n_in[..., None, :] + r * (c[:, None] * t1[..., None, :]
                                      + s[:, None] * t2[..., None, :]))
