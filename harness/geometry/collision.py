"""The collision surface: the boundary of the union of an object's convex parts (CoACD).

The simulation touches the convex parts, not the mesh (harness.sim.scene). On scans the
two differ: CoACD's remeshing inflates (contacts planned on the mesh lie 1.0-3.3 mm inside
the parts of tomato_soup_can and mustard_bottle) and its hulls bridge concavities and
smooth scan noise (planned normals 7-146 deg off the parts'), so the scene's geometry
check (the protocol's geometry_tol_m / geometry_tol_deg) marks such grasps
``geometry_mismatch``. Planning on samples of this surface (PlanConfig.surface =
"collision") plans on what the fingertips can touch.

A part is a convex polytope ``{p : n_f . p + d_f <= 0 for every facet f}`` (qhull's plane
equations, unit outward ``n_f``). A point of part i's boundary is on the union's boundary
when it lies inside no other part; its outward normal is the facet's. Samples are drawn
area-weighted on every part's facets and those inside another part are rejected, which
keeps the accepted points uniform on the union's boundary (rejection sampling), then
thinned as the mesh samplers do (harness.geometry.sampling: "even" = farthest-point
sampling of a dense cloud, "random" = i.i.d.).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from harness.core.errors import MeshError

# Collision-surface sample methods (the mesh samplers' "even" and "random"; "facets" are
# the mesh's decimated faces, which a union of hulls does not have).
COLLISION_METHODS = ("even", "random")
# Distance (m) under which a point counts as on a facet plane of another part: ~1e7 x the
# rounding of plane offsets at object scale (0.1 m x 1e-16), far below any geometry.
ON_PLANE_TOL_M = 1e-9
# Two facet normals are the same orientation when their cosine exceeds this (coplanar,
# same-side faces of two touching parts: the point is kept once, on the lower part index).
SAME_NORMAL_COS = 1.0 - 1e-9
_MAX_ROUNDS = 64  # rejection rounds before giving up (a union with almost no boundary)


def part_planes(parts) -> list[np.ndarray]:
    """Facet planes (F, 4) of each convex part ``(vertices (V, 3), faces)``: rows (unit
    outward normal, offset d), so ``n . p + d`` is the signed distance to the facet plane
    (qhull's equations; the same as harness.sim.shake.part_planes)."""
    from scipy.spatial import ConvexHull
    return [ConvexHull(np.asarray(v, float)).equations for v, _ in parts]


def union_signed_distance(points, planes) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (N,) m of points to the union of convex parts and the outward unit
    normal (N, 3) of the attaining facet, object frame.

    Per part the distance is ``max_f n_f . p + d_f`` (exact inside and on the boundary,
    and outside wherever the nearest point lies inside a facet; a lower bound near edges);
    the union's is the minimum over parts. Negative inside, 0 on the boundary.
    """
    p = np.asarray(points, float).reshape(-1, 3)
    best = np.full(len(p), np.inf)
    nrm = np.zeros((len(p), 3))
    for eq in planes:
        s = p @ eq[:, :3].T + eq[:, 3]
        k = np.argmax(s, axis=1)
        sk = s[np.arange(len(p)), k]
        better = sk < best
        nrm[better] = eq[k[better], :3]
        best = np.where(better, sk, best)
    return best, nrm


@dataclass(frozen=True, eq=False)
class CollisionSurface:
    """The boundary of the union of convex parts, as facet triangles to sample.

    planes:    per part, (F, 4) facet planes (unit outward normal, offset), metres.
    triangles: (T, 3, 3) every part's facet triangles, object frame, metres.
    part:      (T,) the part each triangle belongs to.
    normals:   (T, 3) each triangle's unit outward normal (its facet plane's).
    area:      (T,) triangle areas, m^2.
    """

    planes: tuple[np.ndarray, ...]
    triangles: np.ndarray
    part: np.ndarray
    normals: np.ndarray
    area: np.ndarray

    @classmethod
    def from_parts(cls, parts) -> CollisionSurface:
        """From convex parts ``((vertices (V, 3), faces (F, 3)), ...)`` (a
        ConvexDecomposition's ``parts``), object frame, metres."""
        from scipy.spatial import ConvexHull
        if len(parts) == 0:
            raise MeshError("the collision surface needs at least one convex part; "
                            "decompose the object first (harness.geometry.decomposition)")
        planes, tris, part, nrm = [], [], [], []
        for i, (v, _) in enumerate(parts):
            hull = ConvexHull(np.asarray(v, float))  # always triangulated (scipy: "Qt")
            planes.append(hull.equations)
            tris.append(hull.points[hull.simplices])
            part.append(np.full(len(hull.simplices), i, np.int64))
            nrm.append(hull.equations[:, :3])
        tri = np.concatenate(tris)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                    axis=1)
        return cls(tuple(planes), tri, np.concatenate(part), np.concatenate(nrm), area)

    @property
    def n_parts(self) -> int:
        return len(self.planes)

    @functools.cached_property
    def _boxes(self) -> np.ndarray:
        """(P, 2, 3) each part's bounding box (from its triangles), metres."""
        out = np.empty((self.n_parts, 2, 3))
        for i in range(self.n_parts):
            t = self.triangles[self.part == i].reshape(-1, 3)
            out[i] = t.min(axis=0), t.max(axis=0)
        return out

    def on_boundary(self, points, part, normals, clearance_m: float = 0.0) -> np.ndarray:
        """(N,) bool: points of part ``part[j]``'s facets with normal ``normals[j]`` that
        lie on the union's boundary and that a fingertip sphere of radius ``clearance_m``
        can touch alone.

        Kept when, for every other part k, the sphere touching the point from outside
        (centre ``p + clearance_m * n``) does not enter part k: ``sdf_k(centre) >=
        clearance_m`` (per-part signed distance ``max_f n_f . x + d_f``, 1-Lipschitz, so a
        point inside part k always fails; near k's edges it underestimates the distance,
        which only rejects more). With clearance 0 that is "inside no other part". A
        point on a same-side coplanar face of another part is kept on the lower part
        index only (shared faces count once); on any other face of another part (a
        face-to-face seam) it is dropped. Why a clearance: CoACD's parts of a scanned box
        are slabs 10 um apart, whose facing faces are the union's boundary but no tip can
        reach them; grasps planned there jam or lose contact (docs/objects.md, "Collision
        surface").
        """
        p = np.asarray(points, float)
        nrm = np.asarray(normals, float)
        r = float(clearance_m)
        q = p + r * nrm
        keep = np.ones(len(p), bool)
        pad = r + ON_PLANE_TOL_M
        lo, hi = self._boxes[:, 0] - pad, self._boxes[:, 1] + pad
        for k, eq in enumerate(self.planes):
            # only a sphere centre within r of part k's box can enter it (cheap pre-filter)
            near = np.flatnonzero(keep & (part != k)
                                  & np.all((q >= lo[k]) & (q <= hi[k]), axis=1))
            if len(near) == 0:
                continue
            drop = (q[near] @ eq[:, :3].T + eq[:, 3]).max(axis=1) < r - ON_PLANE_TOL_M
            s_p = p[near] @ eq[:, :3].T + eq[:, 3]              # (m, F)
            on = ~drop & (np.abs(s_p.max(axis=1)) <= ON_PLANE_TOL_M)
            if on.any():
                # on part k's boundary: a same-side coplanar face is kept on one part only
                same = ((np.abs(s_p[on]) <= ON_PLANE_TOL_M)
                        & (nrm[near[on]] @ eq[:, :3].T > SAME_NORMAL_COS)).any(axis=1)
                drop[np.flatnonzero(on)] = ~(same & (part[near[on]] < k))
            keep[near[drop]] = False
        return keep

    def random_points(self, m: int, rng: np.random.Generator, clearance_m: float = 0.0
                      ) -> tuple[np.ndarray, np.ndarray]:
        """``m`` uniform random points on the union's boundary that a sphere of radius
        ``clearance_m`` can touch (``on_boundary``) and their outward normals
        (area-weighted on the facets, the others rejected; seeded)."""
        p_tri = self.area / self.area.sum()
        got_p: list[np.ndarray] = []
        got_n: list[np.ndarray] = []
        have, frac = 0, 1.0
        for _ in range(_MAX_ROUNDS):
            need = m - have
            draw = int(np.ceil(1.1 * need / max(frac, 1e-3))) + 16
            t = rng.choice(len(p_tri), size=draw, p=p_tri)
            tri = self.triangles[t]
            # uniform barycentric coordinates by reflecting the unit square (as sampling.py)
            u, v = rng.random(draw), rng.random(draw)
            flip = u + v > 1.0
            u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
            pts = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) \
                + v[:, None] * (tri[:, 2] - tri[:, 0])
            ok = self.on_boundary(pts, self.part[t], self.normals[t], clearance_m)
            frac = max(float(ok.mean()), 1e-3)
            got_p.append(pts[ok])
            got_n.append(self.normals[t[ok]])
            have += int(ok.sum())
            if have >= m:
                break
        else:
            raise MeshError(f"could not draw {m} points on the collision surface in "
                            f"{_MAX_ROUNDS} rounds (accepted fraction {frac:.2g}): the "
                            "parts' union has almost no boundary a fingertip of radius "
                            f"{clearance_m:g} m can touch")
        return np.concatenate(got_p)[:m], np.concatenate(got_n)[:m]


def collision_surface_samples(parts, n: int, method: str = "even", seed: int = 0,
                              clearance_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` oriented samples of the boundary of the union of convex ``parts``:
    (points (n, 3) m, object frame; outward unit normals (n, 3), each its facet's).

    ``parts``: a ConvexDecomposition's ``parts`` or a CollisionSurface. ``method``:
    "even" (farthest-point sampling of a seeded dense cloud of EVEN_OVERSAMPLE x n
    points, as the mesh's "even") or "random" (i.i.d. area-weighted). ``seed`` seeds
    every random choice. ``clearance_m``: only points a sphere of this radius (the
    fingertip's, HandConfig.fingertip_radius_m) touches without entering another part
    (CollisionSurface.on_boundary); 0 = every point of the union's boundary.
    """
    if not (np.isfinite(clearance_m) and clearance_m >= 0):
        raise MeshError(f"clearance_m must be a distance >= 0 m, got {clearance_m}")
    from harness.geometry.sampling import EVEN_MAX_CLOUD, EVEN_OVERSAMPLE, farthest_point_order
    n = int(n)
    if n < 4:
        raise MeshError(f"need at least 4 surface samples for a four-contact grasp, got {n}")
    if method not in COLLISION_METHODS:
        raise MeshError(f"sample method {method!r} is not available on the collision "
                        f"surface; valid: {', '.join(COLLISION_METHODS)}")
    surf = parts if isinstance(parts, CollisionSurface) else CollisionSurface.from_parts(parts)
    rng = np.random.default_rng(seed)
    if method == "random":
        return surf.random_points(n, rng, clearance_m)
    # the same cloud size as harness.geometry.sampling.even_samples
    m = int(min(max(EVEN_OVERSAMPLE * n, 4 * n), max(EVEN_MAX_CLOUD, 2 * n)))
    cloud, nrm = surf.random_points(m, rng, clearance_m)
    order = farthest_point_order(cloud, n, int(rng.integers(m)))
    return cloud[order], nrm[order]


def check_grasps_on_collision_surface(obj, grasps, parts, tol_rel: float | None = None,
                                      angle_tol_deg: float | None = None,
                                      source: str = "grasps"
                                      ) -> tuple[np.ndarray, np.ndarray]:
    """Refuse grasps whose contacts are not on the collision surface of ``obj``: the
    boundary of the union of ``parts`` (a ConvexDecomposition's parts or a
    CollisionSurface), for grasps planned with PlanConfig.surface = "collision".

    What "on the surface" means for them: each contact within ``tol_rel * obj.rho`` of the
    union's boundary (|signed distance|), and its outward normal within ``angle_tol_deg``
    of the normal of the facet attaining that distance. The defaults are the mesh check's
    (harness.geometry.surface_index.check_grasps_on_surface: SURFACE_TOL_REL, NORMAL_TOL_DEG);
    such a contact may be millimetres off the mesh (CoACD's inflation, the lid CoACD
    closes on an open scan), which the mesh check would refuse. Rows are numbered from 1
    as in the CSV; raises :class:`GraspSurfaceError` naming the first bad row.

    Returns ``(distance_rel, angle_deg)``, each (G, 4): |signed distance| / rho and the
    normal angle, degrees.
    """
    from harness.core.errors import GraspSurfaceError
    from harness.geometry.surface_index import NORMAL_TOL_DEG, SURFACE_TOL_REL, first_bad_contact
    tol_rel = SURFACE_TOL_REL if tol_rel is None else float(tol_rel)
    angle_tol_deg = NORMAL_TOL_DEG if angle_tol_deg is None else float(angle_tol_deg)
    g = len(grasps)
    if g == 0:
        return np.zeros((0, 4)), np.zeros((0, 4))
    planes = parts.planes if isinstance(parts, CollisionSurface) else part_planes(parts)
    pts = np.asarray(grasps.points, dtype=float).reshape(-1, 3)
    nrm = np.asarray(grasps.normals, dtype=float).reshape(-1, 3)
    with np.errstate(all="ignore"):
        d, fn = union_signed_distance(pts, planes)
        ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", nrm, fn), -1.0, 1.0)))
    dist_rel = (np.abs(d) / obj.rho).reshape(g, 4)
    ang = ang.reshape(g, 4)
    bad = ~(dist_rel <= tol_rel) | ~(ang <= angle_tol_deg)   # NaN is bad
    if not bad.any():
        return dist_rel, ang
    r, k, where = first_bad_contact(bad, grasps, source)
    if not dist_rel[r, k] <= tol_rel:
        raise GraspSurfaceError(f"{where} (columns p{k}_x..p{k}_z) is "
                                f"{float(d.reshape(g, 4)[r, k]):.4g} m from the collision "
                                f"surface of {obj.name!r} ({dist_rel[r, k]:.3g} rho > "
                                f"tolerance {tol_rel:g} rho; the row says surface = "
                                "collision: were these grasps planned on other parts, e.g. "
                                "another [decomposition]?)")
    raise GraspSurfaceError(f"{where} (columns n{k}_x..n{k}_z): the normal is "
                            f"{ang[r, k]:.1f} deg off the collision surface normal of "
                            f"{obj.name!r} (tolerance {angle_tol_deg:g} deg)")
