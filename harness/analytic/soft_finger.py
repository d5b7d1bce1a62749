"""Soft-finger contacts: Coulomb friction plus a torsional moment about the contact normal.

A soft fingertip touches over a patch, not a point, so besides a force inside its friction
cone it can resist a twist about the normal (Howe & Cutkosky, "Practical force-motion
models for sliding manipulation", 1996; MuJoCo's condim 4). Contact i transmits

    f = f_n n_in + f_t,   tau_n n_in,    |f_t|^2 / mu^2 + tau_n^2 / torsion_m^2 <= f_n^2,

the elliptic limit surface with torsion_m (m) the torsional friction coefficient (the
largest twist per newton of normal force; MuJoCo's ``friction[1]``). Its wrench on the
object, in the rho-scaled space of harness.analytic.wrench, is
``w = (f, ((p - c) x f + tau_n n_in) / rho)``.

The ellipsoid of unit normal force is linearised *inscribed*, as the hard-finger cone is
(harness.analytic.friction): every generator lies on its boundary, so the polytope lies
inside it and epsilon and capacities are under-estimated, never over-estimated. The
generators of a contact are, in this order:

1. the m equator edges ``n_in + mu (cos t_j t1 + sin t_j t2)``, tau_n = 0: the hard-finger
   cone exactly, first edge towards the contacts' centroid (so results turn with the
   object; where the centroid lies on the normal, as in a two-finger pinch, the world-axis
   fallback of tangent_frames is used), bit for bit harness.analytic.wrench's
   primitive_wrenches;
2. the two torsion poles ``n_in`` with tau_n = +torsion_m, then -torsion_m: the only
   points of the ellipsoid with the largest twist;
3. ``levels`` intermediate latitudes per hemisphere (optional, default none): at
   latitude phi_l = (pi / 2) l / (levels + 1), l = 1..levels, the m points
   ``n_in + mu cos(phi) (cos t_j t1 + sin t_j t2)`` with tau_n = +-torsion_m sin(phi),
   northern hemisphere first, latitudes upwards.

Equator and poles alone (a bipyramid over the friction polygon) hold the point cone
exactly and the pure twist exactly, for two generators more per contact; the faces in
between sit at 1/sqrt(2) of the ellipsoid for loads that mix sliding and twist, which the
latitudes close from below (levels = 1, 3, 7, ... are nested, so epsilon never decreases
along that sequence). With torsion_m = 0 the poles and latitudes lie inside the point
cone and every result equals the hard-finger one.

Force closure and epsilon follow docs/metrics.md with the L1 budget (sum of normal forces
<= 1): the grasp wrench space is the hull of the generators, epsilon the radius of the
largest origin-centred ball inside it (Ferrari & Canny, "Planning optimal grasps", 1992),
0 when the origin is not strictly inside. Degenerate grasps (non-finite values, fewer than
7 affinely independent generators, qhull refusing the set) are not force closure, never
an exception. docs/soft_finger.md has the model, the closed forms and the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.analytic.capacity import ZERO_TOL, unit_directions
from harness.analytic.friction import check_mu, tangent_frames
from harness.analytic.hull import FC_TOL, qhull  # the point metrics' FC threshold: shared
from harness.analytic.wrench import primitive_wrenches, wrenches
from harness.core import defaults
from harness.core.errors import HarnessError

# singular values of the centred generators below this * the largest one are zero: fewer
# than 6 non-zero ones is a flat set (no interior, epsilon 0)
RANK_TOL = 1e-9
# The torsion coefficient of the harness's fingertips (m), shared by the scene
# (SceneConfig.torsion_m) and the metric (ScoreConfig.torsion_m): a 5 mm rubber fingertip
# at 10 N touches over a patch of a_c ~ 3 mm radius, whose largest twist per newton is
# 0.59-0.67 mu a_c ~ 1 mm at mu = 0.5 (Hertz / uniform pressure, docs/soft_finger.md).
# MuJoCo's own default, 0.005 m, needs an 8.5 mm patch at mu = 1: wider than the tip.
DEFAULT_TORSION_M = 0.001


@dataclass(frozen=True)
class SoftFinger:
    """The soft-finger contact model and its linearisation, validated when built.

    Attributes:
        mu: Coulomb coefficient (dimensionless, >= 0): tangential force <= mu * normal.
        torsion_m: torsional friction coefficient (m, >= 0): twist about the normal
            <= torsion_m * normal force (MuJoCo's condim-4 ``friction[1]``).
        cone_edges: m, equator edges of the inscribed friction polygon (>= 3).
        levels: intermediate latitudes per hemisphere between equator and poles (>= 0).
    """

    mu: float
    torsion_m: float
    cone_edges: int = defaults.CONE_EDGES
    levels: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mu", check_mu(self.mu))
        t = float(self.torsion_m)
        if not (np.isfinite(t) and t >= 0):
            raise HarnessError(f"torsion_m = {self.torsion_m} is out of range; allowed a "
                               "finite length >= 0 (m), e.g. MuJoCo's default 0.005")
        object.__setattr__(self, "torsion_m", t)
        for name, low in (("cone_edges", 3), ("levels", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < low:
                raise HarnessError(f"{name} = {v} is out of range; allowed integers >= {low}")
            object.__setattr__(self, name, int(v))

    @property
    def generators_per_contact(self) -> int:
        """m equator edges, 2 poles and 2 * levels * m latitude points."""
        return self.cone_edges * (1 + 2 * self.levels) + 2

    @property
    def latitudes_rad(self) -> np.ndarray:
        """(levels,) latitudes phi_l = (pi / 2) l / (levels + 1), l = 1..levels."""
        return 0.5 * np.pi * np.arange(1, self.levels + 1) / (self.levels + 1)


def soft_finger_wrenches(points, normals, com, rho: float, mu: float, torsion_m: float,
                         m: int = defaults.CONE_EDGES, levels: int = 0) -> np.ndarray:
    """Primitive wrenches of G grasps of k soft-finger contacts each.

    Args:
        points: (G, k, 3) contact points (m, object frame), any k >= 1.
        normals: (G, k, 3) outward unit surface normals at the points.
        com: (3,) wrench reference point (m), the centre of mass.
        rho: torque scale (m), harness.analytic.wrench's maxRadius.
        mu: Coulomb coefficient (>= 0).
        torsion_m: torsional friction coefficient (m, >= 0).
        m: equator edges of the friction polygon (>= 3).
        levels: intermediate latitudes per hemisphere (>= 0; module docstring).

    Returns:
        (G, k * (m + 2 + 2 * levels * m), 6): the k * m equator wrenches first, exactly
        primitive_wrenches(points, normals, com, rho, mu, m) (contact-major, edge-minor),
        then the 2 k poles (contact-major, +torsion_m first), then the latitude points
        (contact-major, then hemisphere, latitude, edge). Every generator has unit
        normal force, so a convex combination spends a total normal force of 1.
    """
    model = SoftFinger(mu, torsion_m, m, levels)
    pts = np.asarray(points, float)
    n_in = -np.asarray(normals, float)
    equator = primitive_wrenches(pts, normals, com, rho, model.mu, model.cone_edges)
    twist = model.torsion_m * np.array([1.0, -1.0])  # (2,) tau_n of the poles
    poles = wrenches(pts, np.repeat(n_in[..., None, :], 2, axis=-2), com, rho)
    poles[..., 3:] += twist[:, None] * n_in[..., None, :] / float(rho)
    parts = [equator, _flat(poles)]
    if model.levels:
        parts.append(_flat(_latitude_wrenches(pts, n_in, com, rho, model)))
    return np.concatenate(parts, axis=-2)


def _latitude_wrenches(pts, n_in, com, rho, model: SoftFinger) -> np.ndarray:
    """(G, k, 2 * levels * m, 6) wrenches of the intermediate latitudes, on the same
    tangent frames as the equator (first edge towards the centroid)."""
    t1, t2 = tangent_frames(n_in, pts.mean(axis=-2, keepdims=True) - pts)
    theta = 2.0 * np.pi * np.arange(model.cone_edges) / model.cone_edges
    ring = (np.cos(theta)[:, None] * t1[..., None, :]
            + np.sin(theta)[:, None] * t2[..., None, :])  # (G, k, m, 3) unit tangents
    phi = np.concatenate([model.latitudes_rad, -model.latitudes_rad])  # north, then south
    radius = model.mu * np.cos(phi)[:, None, None]  # (2L, 1, 1)
    forces = n_in[..., None, None, :] + radius * ring[..., None, :, :]  # (G, k, 2L, m, 3)
    shape = forces.shape
    w = wrenches(pts, forces.reshape(*shape[:-3], -1, 3), com, rho)
    tau = np.repeat(model.torsion_m * np.sin(phi), model.cone_edges)  # (2L m,)
    w[..., 3:] += tau[:, None] * n_in[..., None, :] / float(rho)
    return w


def _flat(w: np.ndarray) -> np.ndarray:
    """(..., k, q, 6) -> (..., k * q, 6), contact-major."""
    return w.reshape(*w.shape[:-3], w.shape[-3] * w.shape[-2], 6)


def soft_epsilon_l1(points, normals, com, rho: float, mu: float, torsion_m: float,
                    m: int = defaults.CONE_EDGES, levels: int = 0) -> np.ndarray:
    """Ferrari-Canny epsilon (L1 budget) of G soft-finger grasps, (G,) float >= 0.

    One qhull call per grasp (each hull is a different 6-D problem; there is no batched
    hull to share) on the generators of :func:`soft_finger_wrenches`: ``-max`` of the
    facet offsets, 0 when the origin is not strictly inside (force closure) or the set is
    degenerate. Args as :func:`soft_finger_wrenches`.
    """
    w = np.asarray(soft_finger_wrenches(points, normals, com, rho, mu, torsion_m, m, levels))
    flat = w.reshape(-1, w.shape[-2], 6)
    eps = np.array([_hull_epsilon(g) for g in flat])
    return eps.reshape(w.shape[:-2])


def soft_force_closure(points, normals, com, rho: float, mu: float, torsion_m: float,
                       m: int = defaults.CONE_EDGES, levels: int = 0) -> np.ndarray:
    """(G,) bool: the origin strictly inside the soft-finger grasp wrench space
    (:func:`soft_epsilon_l1` > FC_TOL). Args as :func:`soft_finger_wrenches`."""
    return soft_epsilon_l1(points, normals, com, rho, mu, torsion_m, m, levels) > FC_TOL


def _affine_rank_ok(w: np.ndarray) -> bool:
    """Finite, and at least 7 affinely independent points (a 6-D hull has an interior)."""
    if not np.isfinite(w).all() or len(w) < 7:
        return False
    s = np.linalg.svd(w - w.mean(axis=0), compute_uv=False)
    return bool(s[0] > 0 and s[5] > RANK_TOL * s[0])


def _hull_epsilon(w: np.ndarray) -> float:
    """Epsilon of one generator set (n, 6): 0 unless the origin is strictly inside."""
    if not _affine_rank_ok(w):
        return 0.0
    hull = qhull(w)
    if hull is None:
        return 0.0
    eps = float(-hull.equations[:, -1].max())
    return eps if eps > FC_TOL else 0.0


def soft_capacity(points, normals, com, rho: float, mu: float, torsion_m: float, directions,
                  m: int = defaults.CONE_EDGES, levels: int = 0) -> np.ndarray:
    """Radial function of the soft-finger grasp wrench space: the largest t >= 0 with t u
    in the hull of the generators and the origin, per grasp and direction.

    With the L1 budget that is the largest wrench t u the contacts can apply along u with
    a total normal force of 1 (the disturbance -t u is resisted). The origin joins the
    hull so that a direction is never infeasible: for a force-closure grasp the hull
    holds it anyway, and min over u of the capacity is :func:`soft_epsilon_l1` (the ball
    touches the nearest facet where its normal leaves the hull). One HiGHS LP per grasp,
    a block per direction (the blocks are independent; one call amortises the set-up):
    ``max t_d  s.t.  W^T lam_d = t_d u_d,  sum(lam_d) <= 1,  lam_d, t_d >= 0``.

    Args:
        points, normals, com, rho, mu, torsion_m, m, levels: as
            :func:`soft_finger_wrenches`; points and normals (G, k, 3), or (k, 3) for
            one grasp.
        directions: (D, 6) non-zero directions (u_f, u_tau) of the rho-scaled wrench
            space, normalised here.

    Returns:
        (G, D) capacities (dimensionless: wrench per newton of total normal force), or
        (D,) for one grasp; 0 where the set is degenerate, never NaN.
    """
    u = unit_directions(directions)
    one = np.ndim(points) == 2
    pts, nrm = (np.asarray(points, float)[None], np.asarray(normals, float)[None]) if one \
        else (np.asarray(points, float), np.asarray(normals, float))
    w = soft_finger_wrenches(pts, nrm, com, rho, mu, torsion_m, m, levels)
    flat = w.reshape(-1, w.shape[-2], 6)
    cap = np.zeros((len(flat), len(u)))
    for g, wg in enumerate(flat):
        if np.isfinite(wg).all() and len(u):
            cap[g] = _radial_lp(wg, u)
    return cap[0] if one else cap.reshape(*w.shape[:-2], len(u))


def _radial_lp(w: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(D,) largest t with t u_d in conv({0} u rows of w), one block LP for all d."""
    from scipy.optimize import linprog
    from scipy.sparse import block_diag

    n, d = len(w), len(u)
    blocks = [np.hstack([w.T, -u[i][:, None]]) for i in range(d)]  # W^T lam - t u = 0
    a_eq = block_diag(blocks, format="csr")
    a_ub = block_diag([np.hstack([np.ones((1, n)), np.zeros((1, 1))])] * d, format="csr")
    cost = np.zeros(d * (n + 1))
    cost[n::n + 1] = -1.0
    res = linprog(cost, A_ub=a_ub, b_ub=np.ones(d), A_eq=a_eq, b_eq=np.zeros(6 * d),
                  bounds=(0, None), method="highs")
    if res.status != 0:  # lam = 0, t = 0 is feasible and t is bounded: never expected
        raise HarnessError(f"soft-finger capacity LP failed ({res.message}) on {n} "
                           f"generators and {d} directions")
    t = res.x[n::n + 1].copy()
    t[t < ZERO_TOL] = 0.0
    return t


__all__ = ["DEFAULT_TORSION_M", "FC_TOL", "SoftFinger", "soft_capacity", "soft_epsilon_l1",
           "soft_finger_wrenches", "soft_force_closure"]
