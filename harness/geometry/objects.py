"""ObjectModel: the objects users grasp, loaded or generated, validated, with mass properties.

Conventions (../shared/ARCHITECTURE.md): SI units, the mesh's own frame, centre of mass
from trimesh's volume integrals at a uniform density, outward normals, and
``rho`` = largest distance from the centre of mass to a vertex (GraspIt!'s maxRadius),
which scales torques so that epsilon is dimensionless.
"""

from __future__ import annotations

import functools
import hashlib
import warnings as _warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.core.errors import (
    FlatMeshError,
    GraspSurfaceError,
    MeshError,
    MeshFormatError,
    MeshWarning,
    MultiBodyError,
    NonFiniteMeshError,
    UnknownObjectError,
)

DEFAULT_DENSITY = 500.0  # kg/m^3, a household-plastic/wood middle value (docs/protocol.md)
MAX_EXTENT_M = 2.0  # larger meshes are almost surely in millimetres
# Surface samples and contact checks use a copy decimated to this many faces when the mesh
# has more (mass properties and the convex decomposition keep the full mesh). The facet
# sampler needs ~1.25 n faces, so 10^5 loses nothing for n <= 80 000 samples; it is 6 x the
# largest shipped model (16 384 faces); a 1.3 M-face scan otherwise took 1.4-1.9 GB and
# 53 s to score 100 grasps (issue 11). Measured in benchmarks/big_mesh.py.
MAX_SAMPLING_FACES = 100_000
# Components whose bounding boxes are apart by more than this fraction of the mesh's
# largest extent cannot touch: they are separate bodies, not one rigid object.
BODY_GAP_REL = 1e-3
# check_grasps_on_surface defaults, measured on the 9 built-ins and 12 models with facet
# (200 / 800 / 3000), even (800) and random (2000) samples: contacts lie at most 0.0123 rho
# from the surface (power_drill, 200 facets) and, within 0.03 rho, some face's normal is
# within 14.4 deg of the contact normal (lemon, 200 facets; 0 deg for even and random).
# About 2 x those: an inward normal is 180 deg off, a millimetre file ~1000 rho away.
SURFACE_TOL_REL = 0.03
NORMAL_TOL_DEG = 30.0
# A solid's mean thickness 2 V / A (a sheet of thickness t: exactly t) below this fraction
# of its largest extent is a sheet, not a graspable solid. Measured: the thinnest shipped
# object is the cup (4 mm walls), 5.3e-2; a sheet of paper (0.1 mm in 0.3 m) is 3e-4. The
# old test (volume below 1e-9 of the bounding cube) let a 1e-10 m thick box through.
MIN_THICKNESS_REL = 1e-4
# Hand-held sizes: outside them a mesh is loaded with a warning naming --scale (the
# largest shipped model is 0.21 m, the smallest 0.045 m; pybullet_data's duck.obj is
# 1.65 units across because its URDF scales it).
HAND_SIZE_M = (0.01, 0.5)
# Ordered component pairs with overlapping boxes tested for interpenetration at load (each
# a winding-number test on a vertex subsample; the whole load of a VHACD teddy, 2 432 faces
# in 15 pieces, took 1.3 s on a loaded 2-core machine).
MAX_OVERLAP_PAIRS = 400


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
        them, and a grasp planned on them scored force closure (issue h7).
        """
        mesh = self.mesh
        if self._cavity_faces is not None and len(self._cavity_faces):
            keep = np.ones(len(mesh.faces), dtype=bool)
            keep[np.asarray(self._cavity_faces)] = False
            mesh = mesh.submesh([np.flatnonzero(keep)], append=True)
        if len(mesh.faces) <= MAX_SAMPLING_FACES:
            return mesh
        # The decimation costs seconds to a minute (38 s for 204 800 faces on a loaded
        # 2-core machine) and plan, score, shake and every sweep task need the same copy:
        # kept in the one on-disk cache (harness.core.cache), keyed by the mesh content.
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
        ``facets`` (seed 000): centres of the mesh refined then decimated to about ``n``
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


# ---------------------------------------------------------------------------------------
# built-ins: household-sized primitives (Borst et al.'s statistics set) plus non-convex ones
# ---------------------------------------------------------------------------------------
def _box():
    import trimesh
    return trimesh.creation.box(extents=(0.10, 0.06, 0.04))


def _cylinder():
    import trimesh
    return trimesh.creation.cylinder(radius=0.03, height=0.12, sections=64)


def _sphere():
    import trimesh
    return trimesh.creation.icosphere(subdivisions=4, radius=0.04)


def _cone():
    import trimesh
    m = trimesh.creation.cone(radius=0.04, height=0.10, sections=64)
    return m


def _torus():
    import trimesh
    return trimesh.creation.torus(major_radius=0.045, minor_radius=0.015,
                                  major_sections=48, minor_sections=24)


def _capsule():
    import trimesh
    return trimesh.creation.capsule(height=0.08, radius=0.025, count=(32, 32))


def _ellipsoid():
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    m.apply_scale((0.05, 0.035, 0.025))
    return m


def _l_shape():
    """An L-shaped bracket: 12 x 8 cm outline, 3 cm arms, 4 cm thick (non-convex)."""
    import trimesh
    outline = np.array([[0, 0], [0.12, 0], [0.12, 0.03], [0.03, 0.03], [0.03, 0.08],
                        [0, 0.08]], dtype=float)
    tris = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
    m = trimesh.creation.extrude_triangulation(outline, tris, height=0.04)
    m.apply_translation(-m.bounds.mean(axis=0))
    return m


def _cup():
    """A mug-like cup without handle: 8 cm tall, 3.5 cm outer radius, 4 mm walls."""
    import trimesh
    r_out, r_in, h, base = 0.035, 0.031, 0.08, 0.006
    # Closed profile in the (r, z) plane, revolved about z (counter-clockwise: outward normals).
    profile = np.array([[0.0, 0.0], [r_out, 0.0], [r_out, h], [r_in, h], [r_in, base],
                        [0.0, base]])
    m = trimesh.creation.revolve(profile, sections=64)
    if m.volume < 0:
        m.invert()
    m.apply_translation((0, 0, -h / 2))
    return m


BUILTINS: dict[str, Callable[[], object]] = {
    "box": _box, "cylinder": _cylinder, "sphere": _sphere, "cone": _cone, "torus": _torus,
    "capsule": _capsule, "ellipsoid": _ellipsoid, "l_shape": _l_shape, "cup": _cup,
}
PRIMITIVES = ("box", "cylinder", "sphere", "cone", "torus", "capsule", "ellipsoid")


# ---------------------------------------------------------------------------------------
# loading and validation
# ---------------------------------------------------------------------------------------
def load_object(name_or_path: str | Path, scale: float = 1.0,
                density: float = DEFAULT_DENSITY,
                allow_multibody: bool = False) -> ObjectModel:
    """A built-in object by name, or a mesh file (OBJ, STL, PLY, anything trimesh loads).

    The mesh is repaired (duplicate vertices merged, winding and normals fixed, small
    holes filled) and refused with a :class:`MeshError` subclass when it cannot be used:
    unreadable (:class:`MeshFormatError`), NaN/inf vertices (:class:`NonFiniteMeshError`),
    no volume (:class:`FlatMeshError`), several disjoint bodies (:class:`MultiBodyError`,
    unless ``allow_multibody``). Repairs that change what the file says are issued as
    :class:`MeshWarning` and kept in ``ObjectModel.warnings``.
    """
    if not (np.isfinite(scale) and scale > 0):
        raise MeshError(f"scale must be a positive number, got {scale}")
    key = str(name_or_path)
    if key in BUILTINS:
        mesh = BUILTINS[key]()
        return _validated(key, mesh, scale, density, source=f"builtin:{key}",
                          allow_multibody=allow_multibody)
    path = Path(key).expanduser()
    if not path.exists() and path.suffix == "" and "/" not in key:
        from harness.geometry.models import shipped_model_path
        path = shipped_model_path(key) or path  # a real mesh in models/ (in metres)
    if not path.exists():
        if path.suffix == "" and "/" not in key:
            from harness.geometry.models import shipped_model_names
            names = shipped_model_names()
            models = f"; models: {', '.join(names)}" if names else ""
            raise UnknownObjectError(f"unknown object {key!r}; built-ins: "
                                     f"{', '.join(BUILTINS)}{models} (or give a mesh file "
                                     "path)")
        raise MeshError(f"mesh file not found: {path}")
    mesh = _read_mesh(path)
    return _validated(path.stem, mesh, scale, density, source=str(path.resolve()),
                      allow_multibody=allow_multibody)


def _read_mesh(path: Path):
    """Read without processing, refuse NaN/inf (trimesh's processing would drop those
    vertices silently, moving the centre of mass), then build the processed mesh."""
    import trimesh
    if path.is_dir():
        raise MeshError(f"mesh path {path} is a folder; give a mesh file (OBJ, STL or PLY)")
    if path.stat().st_size == 0:  # PLY's reader said "Not a ply file!"
        raise MeshFormatError(f"mesh file {path} is empty (0 bytes); export the mesh again "
                              "as OBJ, STL or PLY")
    try:
        # NaN vertices make trimesh's face normals warn; the refusal below says it in one line.
        with np.errstate(all="ignore"), _warnings.catch_warnings():
            _warnings.simplefilter("ignore", RuntimeWarning)
            loaded = trimesh.load(str(path), force="mesh", process=False)
    except (ModuleNotFoundError, UnicodeDecodeError):
        # trimesh falls back to charset detection when a text format is not UTF-8 text.
        raise MeshFormatError(f"cannot read mesh file {path}: its bytes are not a valid "
                              f"{path.suffix.lstrip('.').upper() or 'mesh'} file (binary "
                              "garbage or another format); export it again as OBJ, STL or "
                              "PLY") from None
    except Exception as exc:
        raise MeshFormatError(f"cannot read mesh file {path}: {type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else 'unreadable'}; "
                              "use a triangle mesh in OBJ, STL or PLY format") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshFormatError(f"{path} holds no triangle mesh (got {type(loaded).__name__}); "
                              "use a triangle mesh in OBJ, STL or PLY format")
    if len(loaded.faces) == 0:
        # force="mesh" drops a point cloud's points: say what the file holds.
        try:
            raw = trimesh.load(str(path), process=False)
        except Exception:
            raw = None
        if isinstance(raw, trimesh.PointCloud) and len(raw.vertices):
            loaded = trimesh.Trimesh(np.asarray(raw.vertices), np.zeros((0, 3), np.int64),
                                     process=False)
    v = np.asarray(loaded.vertices, dtype=float)
    _check_finite(v, f"mesh file {path}")
    try:
        return trimesh.Trimesh(v, np.asarray(loaded.faces, dtype=np.int64), process=True)
    except Exception as exc:  # faces pointing past the vertex list
        raise MeshFormatError(f"mesh file {path} has invalid faces ({exc}); export it again "
                              "as OBJ, STL or PLY") from None


def _check_finite(v: np.ndarray, what: str) -> None:
    bad = ~np.all(np.isfinite(v), axis=1) if v.ndim == 2 else ~np.isfinite(v)
    if np.any(bad):
        first = v[np.flatnonzero(bad)[0]] if v.ndim == 2 else v[bad][:1]
        raise NonFiniteMeshError(f"{what} has {int(bad.sum())} of {len(v)} vertices with NaN "
                                 f"or infinite coordinates (first: {np.asarray(first).tolist()});"
                                 " fix or remove those vertices (and their faces) in the file")


def mesh_from_arrays(name: str, vertices, faces, scale: float = 1.0,
                     density: float = DEFAULT_DENSITY,
                     allow_multibody: bool = False) -> ObjectModel:
    """An ObjectModel from raw vertex/face arrays (validated like a file)."""
    import trimesh
    v = np.asarray(vertices, dtype=float).reshape(-1, 3)
    _check_finite(v, f"mesh {name!r}")
    mesh = trimesh.Trimesh(v, np.asarray(faces, dtype=np.int64).reshape(-1, 3), process=True)
    return _validated(name, mesh, scale, density, source=f"arrays:{name}",
                      allow_multibody=allow_multibody)


def _validated(name: str, mesh, scale: float, density: float, source: str,
               allow_multibody: bool = False) -> ObjectModel:
    import trimesh
    if len(mesh.vertices) > 0 and len(mesh.faces) == 0:
        raise MeshFormatError(f"mesh {name!r} has {len(mesh.vertices)} vertices and no faces "
                              "(a point cloud, not a surface); reconstruct a triangle mesh "
                              "(e.g. Poisson or ball pivoting in MeshLab or Open3D) and save "
                              "it as OBJ, STL or PLY")
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise MeshError(f"mesh {name!r} is empty (no vertices or faces); use a triangle mesh "
                        "in OBJ, STL or PLY format")
    _check_finite(np.asarray(mesh.vertices, dtype=float), f"mesh {name!r}")
    mesh = mesh.copy()
    if scale != 1.0:
        mesh.apply_scale(scale)
    ext = mesh.extents
    if np.max(ext) > MAX_EXTENT_M:
        raise MeshError(f"mesh {name!r} is {np.max(ext):.4g} m across (> {MAX_EXTENT_M} m): "
                        f"it is almost surely in millimetres; use scale=0.001 for millimetres "
                        f"(--scale 0.001 on the command line)")
    flat = FlatMeshError(f"mesh {name!r} has zero volume (flat or degenerate: extents "
                         f"{np.round(ext, 6).tolist()} m); a grasp needs a solid object")
    warnings: list[str] = []
    # A flat or degenerate mesh makes trimesh divide by a zero volume: the one-line error
    # below says so, numpy's RuntimeWarnings would only print noise before it.
    with np.errstate(all="ignore"), _warnings.catch_warnings():
        _warnings.simplefilter("ignore", RuntimeWarning)
        mesh.merge_vertices()
        mesh.update_faces(mesh.unique_faces())
        # Zero-area faces add nothing to the volume integrals, but a CAD export's slivers
        # (robosuite's milk.stl has 7) close the surface: dropping them opened a watertight
        # mesh, and its mass came from the convex hull (5 % heavy, centre of mass 3.5 mm
        # off). The closed copy keeps them for the mass properties only.
        closed = mesh.copy() if mesh.is_watertight else None
        mesh.update_faces(mesh.nondegenerate_faces())
        mesh.remove_unreferenced_vertices()
        if len(mesh.faces) < 4:
            raise flat
        trimesh.repair.fix_winding(mesh)
        trimesh.repair.fix_inversion(mesh)
        n_faces = len(mesh.faces)
        trimesh.repair.fill_holes(mesh)
        if len(mesh.faces) > n_faces:
            warnings.append(f"mesh {name!r} had holes: {len(mesh.faces) - n_faces} "
                            "triangles added to close them (check the mass below, or "
                            "close the holes in the file)")
        bodies = _disjoint_bodies(mesh)
        overlaps = _interpenetrating_pairs(mesh)
        if overlaps:
            warnings.append(f"mesh {name!r} has {overlaps} pair(s) of interpenetrating "
                            "closed components (e.g. convex pieces): the volume integrals "
                            "count their overlap twice, so mass and centre of mass are off; "
                            "merge them into one surface (a boolean union) for exact values")
        if bodies > 1:
            what = (f"mesh {name!r} has {bodies} disjoint bodies (parts whose bounding boxes "
                    f"are apart)")
            if not allow_multibody:
                raise MultiBodyError(f"{what}; a grasp holds one rigid object: keep one body "
                                     "in the file (e.g. one of trimesh's mesh.split()), or in "
                                     "Python pass allow_multibody=True to load_object")
            warnings.append(f"{what}: treated as one rigid object (allow_multibody=True)")
        mass_mesh, hull_mass = mesh, False
        if not mesh.is_watertight and closed is not None:
            trimesh.repair.fix_winding(closed)
            if closed.volume < 0:
                closed.invert()
            mass_mesh = closed
        elif not mesh.is_watertight:
            try:
                mass_mesh, hull_mass = mesh.convex_hull, True
            except Exception:  # qhull refuses flat point sets
                raise flat from None
            warnings.append(f"mesh {name!r} is not watertight after repair: mass properties "
                            "come from its convex hull")
        elif mesh.volume < 0:
            mesh.invert()
        vol = float(mass_mesh.volume)
        area = float(mass_mesh.area)
        thickness = 2.0 * vol / area if area > 0 else 0.0
        if not np.isfinite(vol) or vol <= 0 or not np.isfinite(thickness) \
                or thickness < MIN_THICKNESS_REL * float(np.max(ext)):
            if np.isfinite(vol) and vol > 0:
                raise FlatMeshError(f"mesh {name!r} is a sheet, not a solid: mean thickness "
                                    f"2V/A = {thickness:.3g} m for {np.max(ext):.3g} m across "
                                    f"(< {MIN_THICKNESS_REL:g} of its size); a grasp needs a "
                                    "solid object (give the sheet a thickness)")
            raise flat
    cavities = _cavity_faces(mesh) if mass_mesh is mesh else None
    if cavities is not None and len(cavities):
        warnings.append(f"mesh {name!r} encloses cavities ({len(cavities)} inward-facing "
                        "faces): they count in the mass (hollow) but are not sampled for "
                        "contacts (no fingertip reaches them)")
    size = float(np.max(ext))
    if not HAND_SIZE_M[0] <= size <= HAND_SIZE_M[1]:
        hint = ("if the file is already in metres, drop the scale" if scale < 1.0 else
                "if the file is not in metres, give its factor to metres as scale (--scale "
                "0.01 for centimetres; a robot description may scale the mesh itself)"
                if size > HAND_SIZE_M[1] else "check the file's units (scale, --scale, "
                "converts them to metres)")
        warnings.append(f"mesh {name!r} is {size:.4g} m across, outside hand-held sizes "
                        f"({HAND_SIZE_M[0]:g}-{HAND_SIZE_M[1]:g} m): mass "
                        f"{vol * float(density):.4g} kg at {float(density):g} kg/m^3; {hint}")
    if len(mesh.faces) > MAX_SAMPLING_FACES:
        warnings.append(f"mesh {name!r} has {len(mesh.faces)} faces (> {MAX_SAMPLING_FACES}):"
                        f" surface samples and contact checks use a copy simplified to "
                        f"{MAX_SAMPLING_FACES} faces; mass properties and the convex "
                        "decomposition use the full mesh")
    for w in warnings:  # through the warnings module, so the CLI and the sweep log show it
        _warnings.warn(w, MeshWarning, stacklevel=3)
    return ObjectModel(name=name, mesh=mesh, density=float(density), source=source,
                       warnings=tuple(warnings), _mass_mesh=mass_mesh,
                       _hull_mass=hull_mass, _cavity_faces=cavities)


def _disjoint_bodies(mesh) -> int:
    """Number of groups of connected components whose bounding boxes touch or overlap.

    Components that interpenetrate (a mug's handle pushed into its wall, as in
    models/mug.obj) are one rigid object; components with a gap between their bounding
    boxes cannot touch. Conservative: interlocked rings would count as one body.
    """
    if mesh.body_count <= 1:
        return 1
    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        return 1
    lo = np.array([p.bounds[0] for p in parts])
    hi = np.array([p.bounds[1] for p in parts])
    gap = BODY_GAP_REL * float(np.max(mesh.extents))
    # touch[i, j]: boxes overlap on every axis, up to the gap.
    touch = np.all((lo[:, None, :] <= hi[None, :, :] + gap)
                   & (lo[None, :, :] <= hi[:, None, :] + gap), axis=2)
    from scipy.sparse.csgraph import connected_components
    return int(connected_components(touch, directed=False)[0])


def _cavity_faces(mesh) -> np.ndarray:
    """Faces of the closed shells of a watertight, outward-oriented mesh that enclose
    negative volume: cavities (their normals point into the hollow)."""
    import trimesh
    if mesh.body_count <= 1 or not mesh.is_watertight:
        return np.zeros(0, dtype=np.int64)
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency,
                                                      node_count=len(mesh.faces))
    tri = np.asarray(mesh.triangles, dtype=float) - mesh.bounds.mean(axis=0)
    signed = np.einsum("fi,fi->f", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    vol = np.bincount(labels, weights=signed)
    return np.flatnonzero(vol[labels] < 0).astype(np.int64)


def _interpenetrating_pairs(mesh, max_work: int = 20_000_000) -> int:
    """Pairs of closed, positively oriented components with a point inside the other.

    Nested shells (a hollow ball's inward-facing inner surface) have negative volume and
    are left out: they subtract correctly. Inside means a generalized winding number above
    1/2 (van Oosterom and Strackee's solid angle per triangle). Bounded: at most
    ``max_work`` point-triangle terms, with vertices subsampled per pair.
    """
    if mesh.body_count <= 1:
        return 0
    parts = [p for p in mesh.split(only_watertight=False)
             if p.is_watertight and p.volume > 0]
    if len(parts) < 2:
        return 0
    lo = np.array([p.bounds[0] for p in parts])
    hi = np.array([p.bounds[1] for p in parts])
    over = np.all((lo[:, None, :] < hi[None, :, :]) & (lo[None, :, :] < hi[:, None, :]),
                  axis=2)
    np.fill_diagonal(over, False)
    # A scan with many fragments: the first pairs say enough (the warning is qualitative).
    pairs = [tuple(ij) for ij in np.argwhere(over)[:MAX_OVERLAP_PAIRS].tolist()]
    if not pairs:
        return 0
    budget = max_work // len(pairs)
    found = set()
    for i, j in pairs:
        if (min(i, j), max(i, j)) in found:
            continue
        tris = np.asarray(parts[j].triangles, dtype=float)
        # Vertices and triangle centroids: two boxes that overlap by half have every
        # vertex on the other's boundary, but face centres inside it.
        v = np.r_[np.asarray(parts[i].vertices, dtype=float),
                  np.asarray(parts[i].triangles_center, dtype=float)]
        v = v[np.all((v > lo[j]) & (v < hi[j]), axis=1)]  # only those in j's box can be in j
        k = max(1, budget // max(len(tris), 1))
        if len(v) == 0:
            continue
        v = v[:: max(1, int(np.ceil(len(v) / k)))]
        if np.any(_winding_numbers(v, tris) > 0.75):  # on the boundary: 0.5
            found.add((min(i, j), max(i, j)))
    return len(found)


def _winding_numbers(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Generalized winding number of each point (m,) w.r.t. triangles (F, 3, 3)."""
    a, b, c = (triangles[None, :, k, :] - points[:, None, :] for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
    det = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc
           + np.einsum("pfi,pfi->pf", b, c) * la + np.einsum("pfi,pfi->pf", c, a) * lb)
    return np.arctan2(det, den).sum(axis=1) / (2 * np.pi)


# ---------------------------------------------------------------------------------------
# closest points on a mesh (scipy only: trimesh's own query needs the optional rtree
# package, which `pip install .` does not bring, so a fresh install crashed in
# `harness score --grasps`)
# ---------------------------------------------------------------------------------------
class TriangleIndex:
    """Exact closest-point and radius queries on a triangle mesh, with scipy k-d trees.

    Triangles are grouped by circumradius about their centroid (powers of two), one
    ``cKDTree`` of centroids per group: a triangle within distance ``d`` of a point has its
    centroid within ``d + r_group`` of it, so a ball query per group finds every candidate
    and the exact point-triangle distance (trimesh.triangles.closest_point) decides. The
    grouping keeps a scan's few large fan triangles from widening every query.
    """

    def __init__(self, mesh) -> None:
        from scipy.spatial import cKDTree
        self.triangles = np.asarray(mesh.triangles, dtype=float)  # (F, 3, 3), metres
        self.face_normals = np.asarray(mesh.face_normals, dtype=float)
        cent = self.triangles.mean(axis=1)
        rad = np.linalg.norm(self.triangles - cent[:, None, :], axis=2).max(axis=1)
        self._tree_all = cKDTree(cent)
        with np.errstate(divide="ignore"):
            level = np.floor(np.log2(np.maximum(rad, 1e-300))).astype(np.int64)
        self._groups = []
        for lv in np.unique(level):
            ids = np.flatnonzero(level == lv)
            self._groups.append((ids, float(rad[ids].max()), cKDTree(cent[ids])))

    def _pairs_within(self, points: np.ndarray, radius: np.ndarray):
        """(point index, face index) pairs whose face centroid may be within radius."""
        pi, fi = [], []
        for ids, r, tree in self._groups:
            hits = tree.query_ball_point(points, radius + r)
            n = np.fromiter(map(len, hits), dtype=np.int64, count=len(points))
            if n.sum():
                pi.append(np.repeat(np.arange(len(points)), n))
                fi.append(ids[np.concatenate([h for h in hits if h]).astype(np.int64)])
        if not pi:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(pi), np.concatenate(fi)

    def _distances(self, points: np.ndarray, pi: np.ndarray, fi: np.ndarray):
        import trimesh
        cp = trimesh.triangles.closest_point(self.triangles[fi], points[pi])
        return cp, np.linalg.norm(cp - points[pi], axis=1)

    def closest(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(closest (m, 3), distance (m,), face index (m,))`` for points (m, 3), metres."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        m = len(pts)
        if m == 0:
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
        # Upper bound: the closest of the triangles with the nearest centroids.
        k = min(4, len(self.triangles))
        _, near = self._tree_all.query(pts, k=k)
        near = np.asarray(near).reshape(m, k)
        _, d0 = self._distances(pts, np.repeat(np.arange(m), k), near.ravel())
        ub = d0.reshape(m, k).min(axis=1)
        pi, fi = self._pairs_within(pts, ub * (1 + 1e-9) + 1e-12)
        pi = np.r_[np.repeat(np.arange(m), k), pi]
        fi = np.r_[near.ravel(), fi]
        cp, d = self._distances(pts, pi, fi)
        order = np.lexsort((d, pi))  # by point, then distance: first of each point wins
        first = order[np.r_[True, pi[order][1:] != pi[order][:-1]]]
        return cp[first], d[first], fi[first]

    def near(self, point, radius: float) -> np.ndarray:
        """Indices of the faces within ``radius`` (m) of one point."""
        p = np.asarray(point, dtype=float).reshape(1, 3)
        pi, fi = self._pairs_within(p, np.array([radius]))
        if len(fi) == 0:
            return fi
        _, d = self._distances(p, pi, fi)
        return fi[d <= radius]


def closest_point_on_mesh(mesh, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(closest (m, 3), distance (m,), face index (m,))`` of points on a trimesh mesh.

    The same values as ``trimesh.proximity.closest_point`` without its rtree dependency
    (ties between faces that share the closest edge or vertex may pick another of them).
    """
    return TriangleIndex(mesh).closest(points)


# ---------------------------------------------------------------------------------------
# grasps against the object
# ---------------------------------------------------------------------------------------
def first_bad_contact(bad: np.ndarray, grasps, source: str) -> tuple[int, int, str]:
    """(row, contact, "<source>: row R (grasp_id G), contact K") of the first True in
    ``bad`` (G, 4): where an on-surface check's message points."""
    r = int(np.flatnonzero(bad.any(axis=1))[0])
    k = int(np.flatnonzero(bad[r])[0])
    gid = int(grasps.grasp_ids[r]) if getattr(grasps, "grasp_ids", None) is not None else r
    return r, k, f"{source}: row {r + 1} (grasp_id {gid}), contact {k}"


def check_grasps_on_surface(obj: ObjectModel, grasps, tol_rel: float = SURFACE_TOL_REL,
                            angle_tol_deg: float = NORMAL_TOL_DEG,
                            source: str = "grasps") -> tuple[np.ndarray, np.ndarray]:
    """Refuse grasps whose contacts are not on ``obj``'s surface; name the first bad row.

    A contact passes when it lies within ``tol_rel * obj.rho`` of the surface and some
    face within that distance has an outward normal within ``angle_tol_deg`` of the
    contact's normal (a scanned mesh's closest face can be a wiggle of the scan, so one
    face is not enough). Rows are numbered from 1 as in the CSV. Raises
    :class:`GraspSurfaceError` whose message says whether the coordinates look like
    millimetres or the normals point inward.

    Returns ``(distance_rel, angle_deg)``, each (G, 4): distance to the surface / rho and
    the smallest angle to a nearby face normal, degrees.
    """
    if not (np.isfinite(tol_rel) and tol_rel > 0):
        raise GraspSurfaceError(f"tol_rel must be a positive fraction of rho, got {tol_rel}")
    if not (np.isfinite(angle_tol_deg) and 0 < angle_tol_deg <= 180):
        raise GraspSurfaceError(f"angle_tol_deg must be in (0, 180], got {angle_tol_deg}")
    g = len(grasps)
    pts = np.asarray(grasps.points, dtype=float).reshape(-1, 3)
    nrm = np.asarray(grasps.normals, dtype=float).reshape(-1, 3)
    if g == 0:
        return np.zeros((0, 4)), np.zeros((0, 4))
    index = obj.surface_index
    tol = tol_rel * obj.rho
    with np.errstate(all="ignore"):
        _, dist, tri = index.closest(pts)
        fn = index.face_normals
        ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", nrm, fn[tri]), -1, 1)))
    # Only the few contacts whose closest face disagrees look further (one small k-d tree
    # query each; a scan's facet samples have ~1-5 % of them).
    for i in np.flatnonzero((ang > angle_tol_deg) & (dist <= tol)):
        ang[i] = _best_nearby_angle(index, nrm[i], pts[i], tol, ang[i])
    dist_rel = (dist / obj.rho).reshape(g, 4)
    ang = ang.reshape(g, 4)
    bad = (dist_rel > tol_rel) | (ang > angle_tol_deg)
    if not bad.any():
        return dist_rel, ang
    r, k, where = first_bad_contact(bad, grasps, source)
    if dist_rel[r, k] > tol_rel:
        d = float(dist_rel[r, k] * obj.rho)
        _, d_mm, _ = index.closest(pts.reshape(g, 4, 3)[r] * 1e-3)
        if np.all(d_mm <= tol):
            raise GraspSurfaceError(f"{where} (columns p{k}_x..p{k}_z) is {d:.4g} m from the "
                                    f"surface of {obj.name!r}, but on it when divided by "
                                    "1000: the coordinates look like millimetres; write "
                                    "grasp files in metres")
        raise GraspSurfaceError(f"{where} (columns p{k}_x..p{k}_z) is {d:.4g} m from the "
                                f"surface of {obj.name!r} ({dist_rel[r, k]:.3g} rho > "
                                f"tolerance {tol_rel:g} rho); are these grasps for another "
                                "object or scale?")
    a = float(ang[r, k])
    if a > 90.0:
        raise GraspSurfaceError(f"{where} (columns n{k}_x..n{k}_z): the normal is {a:.0f} deg "
                                f"off the surface normal of {obj.name!r}: it points inward; "
                                "grasp files hold outward normals (flip the sign)")
    raise GraspSurfaceError(f"{where} (columns n{k}_x..n{k}_z): the normal is {a:.1f} deg off "
                            f"the surface normal of {obj.name!r} (tolerance "
                            f"{angle_tol_deg:g} deg)")


def _best_nearby_angle(index: TriangleIndex, n: np.ndarray, p: np.ndarray, tol: float,
                       current: float) -> float:
    """Smallest angle (deg) between ``n`` and the normal of a face within ``tol`` of ``p``."""
    near = index.near(p, tol)
    if len(near) == 0:
        return current
    cos = index.face_normals[near] @ n
    return min(current, float(np.degrees(np.arccos(np.clip(cos.max(), -1, 1)))))
