"""ObjectModel: a rigid object to grasp, its mesh, uniform density and mass properties.

Conventions (docs/metrics.md): SI units, the mesh's own frame, centre of mass from
trimesh's volume integrals at a uniform density, outward normals, and ``rho`` = largest
distance from the centre of mass to a vertex (GraspIt!'s maxRadius), which scales torques
so that epsilon is dimensionless. Objects are made by :mod:`harness.geometry.loading`.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field

import numpy as np

from harness.core import defaults
from harness.core.errors import MeshError
from harness.geometry.surface_index import TriangleIndex

DEFAULT_DENSITY = defaults.DENSITY  # kg/m^3 (harness.core.defaults)
# Surface samples and contact checks use a copy decimated to this many faces when the mesh
# has more (mass properties and the convex decomposition keep the full mesh): the facet
# sampler needs ~1.25 n faces, so 10^5 loses nothing for n <= 80 000 samples, and memory
# and time stay bounded on million-face scans (docs/objects.md, "Large meshes").
MAX_SAMPLING_FACES = 100_000


@dataclass(frozen=True, eq=False)
class SurfaceSamples:
    """Oriented surface samples of an object.

    points:  (n, 3) float, metres, object frame.
    normals: (n, 3) float, outward unit normals.
    """

    points: np.ndarray
    normals: np.ndarray

    def __post_init__(self) -> None:
        for name in ("points", "normals"):
            arr = np.ascontiguousarray(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.points.shape != self.normals.shape or self.points.ndim != 2 \
                or self.points.shape[1] != 3:
            raise MeshError(f"surface samples need matching (n, 3) arrays, got "
                            f"{self.points.shape} and {self.normals.shape}")

    def __len__(self) -> int:
        return len(self.points)

    @property
    def key(self) -> str:
        """Content hash, for caches keyed by a sample set (e.g. the medial axis)."""
        h = hashlib.sha1(self.points.tobytes())
        h.update(self.normals.tobytes())
        return h.hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """A rigid object: a triangle mesh in its own frame (metres) and a uniform density.

    Mass properties come from trimesh's volume integrals; a mesh that is not
    watertight after repair takes them from its convex hull, and says so in
    ``warnings``.
    """

    name: str
    mesh: object  # trimesh.Trimesh (kept untyped so `import harness` stays light)
    density: float = DEFAULT_DENSITY
    source: str = ""
    warnings: tuple[str, ...] = ()
    _mass_mesh: object = field(default=None, repr=False)
    _hull_mass: bool = field(default=False, repr=False)  # _mass_mesh is the convex hull
    # Faces of the enclosed cavities (inward-facing closed shells), left out of sampling_mesh.
    _cavity_faces: object = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.density) and self.density > 0):
            raise MeshError(f"density must be a positive number of kg/m^3, got {self.density}")
        if self._mass_mesh is None:
            object.__setattr__(self, "_mass_mesh", self.mesh)

    # ---- mass properties (uniform density) -------------------------------------------
    @property
    def hull_mass_properties(self) -> bool:
        """True when mass properties come from the convex hull (mesh not watertight)."""
        return self._hull_mass

    @functools.cached_property
    def volume(self) -> float:
        """Volume in m^3 (of the convex hull if the mesh is not watertight)."""
        return float(self._mass_mesh.volume)

    @property
    def mass(self) -> float:
        """Mass in kg at ``density``."""
        return self.volume * self.density

    @functools.cached_property
    def center_mass(self) -> np.ndarray:
        """(3,) centre of mass, object frame, metres: the wrench reference point."""
        c = np.array(self._mass_mesh.center_mass, dtype=float)
        c.setflags(write=False)
        return c

    @functools.cached_property
    def inertia(self) -> np.ndarray:
        """(3, 3) inertia tensor about the centre of mass, object axes, kg m^2."""
        # trimesh's moment_inertia is about the centre of mass at density 1.
        i = np.array(self._mass_mesh.moment_inertia, dtype=float) * self.density
        i.setflags(write=False)
        return i

    @functools.cached_property
    def rho(self) -> float:
        """Largest distance from the centre of mass to a vertex (GraspIt! maxRadius), m."""
        return float(np.linalg.norm(self.vertices - self.center_mass, axis=1).max())

    @property
    def vertices(self) -> np.ndarray:
        return np.asarray(self.mesh.vertices, dtype=float)

    @property
    def faces(self) -> np.ndarray:
        return np.asarray(self.mesh.faces, dtype=np.int64)

    @property
    def extents(self) -> np.ndarray:
        """(3,) axis-aligned bounding-box size, metres."""
        return np.asarray(self.mesh.extents, dtype=float)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) axis-aligned bounding box [min, max], metres."""
        return np.asarray(self.mesh.bounds, dtype=float)

    @property
    def face_count(self) -> int:
        return len(self.mesh.faces)

    @functools.cached_property
    def sampling_mesh(self):
        """The mesh surface samples and contact checks use (trimesh.Trimesh).

        ``mesh`` itself up to :data:`MAX_SAMPLING_FACES` faces, else a copy decimated to
        that many (quadric error, fast-simplification); ``warnings`` says so at load.
        Enclosed cavities (a hollow ball's inner wall) are left out: no fingertip reaches
        them, and a grasp planned on them would score force closure.
        """
        mesh = self.mesh
        if self._cavity_faces is not None and len(self._cavity_faces):
            keep = np.ones(len(mesh.faces), dtype=bool)
            keep[np.asarray(self._cavity_faces)] = False
            mesh = mesh.submesh([np.flatnonzero(keep)], append=True)
        if len(mesh.faces) <= MAX_SAMPLING_FACES:
            return mesh
        # The decimation costs seconds to a minute (docs/objects.md) and plan, score, shake
        # and every sweep task need the same copy: kept in the one on-disk cache
        # (harness.core.cache), keyed by the mesh content.
        import sys

        import trimesh

        from harness.core.cache import ArrayCache
        cache = ArrayCache("sampling", 1)
        cavities = np.asarray(self._cavity_faces if self._cavity_faces is not None else [])
        key = cache.key(mesh=self.mesh_hash, faces=MAX_SAMPLING_FACES,
                        cavities=hashlib.sha1(cavities.astype(np.int64).tobytes()).hexdigest())
        lo, hi = self.bounds
        pad = 0.01 * float(np.max(self.extents))

        def check(z):
            v, f = z["vertices"], z["faces"]
            if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
                raise ValueError("vertices are not finite (n, 3)")
            if np.any(v < lo - pad) or np.any(v > hi + pad):
                raise ValueError("vertices outside the mesh's bounds")
            if f.ndim != 2 or f.shape[1] != 3 or f.min() < 0 or f.max() >= len(v):
                raise ValueError("faces do not index the vertices")

        z = cache.load(key, check=check)
        if z is not None:
            return trimesh.Trimesh(z["vertices"], z["faces"], process=False)
        print(f"harness: simplifying {self.name!r} ({len(mesh.faces)} faces -> "
              f"{MAX_SAMPLING_FACES}) for surface samples; cached for later runs",
              file=sys.stderr, flush=True)
        try:
            out = mesh.simplify_quadric_decimation(face_count=MAX_SAMPLING_FACES)
        except Exception as exc:  # fast-simplification missing or failed
            raise MeshError(f"mesh {self.name!r} has {self.face_count} faces and could not "
                            f"be simplified to {MAX_SAMPLING_FACES} ({exc}); install "
                            "fast-simplification or simplify the mesh yourself") from exc
        out.fix_normals()
        cache.save(key, {"vertices": np.asarray(out.vertices, dtype=float),
                         "faces": np.asarray(out.faces, dtype=np.int64)})
        return out

    @functools.cached_property
    def surface_index(self) -> TriangleIndex:
        """Closest-point queries on ``sampling_mesh`` (built once per object)."""
        return TriangleIndex(self.sampling_mesh)

    @functools.cached_property
    def mesh_hash(self) -> str:
        """Content hash of the mesh (vertices and faces), for on-disk caches."""
        h = hashlib.sha1(np.ascontiguousarray(self.vertices).tobytes())
        h.update(np.ascontiguousarray(self.faces).tobytes())
        return h.hexdigest()[:16]

    # ---- surface samples -----------------------------------------------------------------
    def surface_samples(self, n: int = 800, method: str = "facets",
                        seed: int = 0) -> SurfaceSamples:
        """Oriented surface samples (points in metres, object frame; outward unit normals).

        ``method`` (harness.geometry.sampling, which documents each):
        ``facets`` (as in Watcharawisetkul and Niparnan, "A Fast Approach in Generating
        High Quality Grasps"): centres of the mesh refined then decimated to about ``n``
        faces, normals from the dense mesh (deterministic; aliases ring-built meshes);
        ``even``: farthest-point sampling of a seeded dense cloud, ``n`` samples spread
        over the whole surface (the planners' default, PlanConfig.sample_method);
        ``random``: ``n`` area-weighted random points. ``seed`` seeds "even" and "random".
        Meshes above MAX_SAMPLING_FACES are sampled on their simplified copy
        (``sampling_mesh``).
        """
        from harness.geometry.sampling import surface_samples
        return SurfaceSamples(*surface_samples(self.sampling_mesh, n, method, seed))

    def with_density(self, density: float) -> ObjectModel:
        """The same shape at another uniform density (mass and inertia scale with it)."""
        if float(density) == self.density:
            return self
        return ObjectModel(self.name, self.mesh, float(density), self.source, self.warnings,
                           self._mass_mesh, self._hull_mass, self._cavity_faces)

    def describe(self) -> dict[str, object]:
        """One row for `harness objects`."""
        e = self.extents
        return {"name": self.name, "mass_kg": round(self.mass, 5),
                "extent_x_m": round(float(e[0]), 4), "extent_y_m": round(float(e[1]), 4),
                "extent_z_m": round(float(e[2]), 4), "faces": self.face_count,
                "rho_m": round(self.rho, 4), "watertight": not self.hull_mass_properties}

