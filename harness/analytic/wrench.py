"""Primitive contact wrenches with torque scaled by rho.

``w = (f, (p - c) x f / rho)``: c is the centre of mass and rho the largest distance
from c to a mesh vertex (GraspIt!'s maxRadius), so forces and scaled torques share a
unit and epsilon is invariant under uniform scaling of the object.
"""

from __future__ import annotations

import numpy as np

from harness.analytic.friction import cone_edges
from harness.core import defaults


def wrenches(points: np.ndarray, forces: np.ndarray, com: np.ndarray,
             rho: float) -> np.ndarray:
    """Wrenches of forces (..., k, 3) applied at points (..., 3) -> (..., k, 6)."""
    r = (np.asarray(points, float) - np.asarray(com, float))[..., None, :]
    f = np.asarray(forces, float)
    tau = np.cross(np.broadcast_to(r, f.shape), f) / float(rho)
    return np.concatenate([f, tau], axis=-1)


def primitive_wrenches(points: np.ndarray, normals: np.ndarray, com: np.ndarray, rho: float,
                       mu: float, m: int = defaults.CONE_EDGES,
                       circumscribed: bool = False) -> np.ndarray:
    """Primitive wrenches of G four-contact grasps.

    points, normals: (G, k, 3) contact points (object frame) and outward unit normals.
    Returns (G, k * m, 6): contact-major, edge-minor. Each cone's first edge leans
    towards the centroid of the grasp's contacts, a direction fixed to the grasp, so the
    linearisation (and epsilon) does not change when object and contacts move rigidly.
    """
    pts = np.asarray(points, float)
    toward = pts.mean(axis=-2, keepdims=True) - pts
    edges = cone_edges(normals, mu, m, circumscribed, toward)  # (G, k, m, 3)
    w = wrenches(pts, edges, com, rho)  # (G, k, m, 6)
    return w.reshape(*w.shape[:-3], w.shape[-3] * w.shape[-2], 6)
