"""ConvexDecomposition: an object's mesh as convex parts (CoACD), cached on disk.

MuJoCo collides meshes through their convex hulls, so a non-convex object (cup, torus,
L-bracket) needs an approximate convex decomposition to touch the fingertips where the
real surface is. We run CoACD (Wei et al., SIGGRAPH 2022, "Approximate convex
decomposition for 3D meshes with collision-aware concavity and tree search") and then

* replace every part by the exact convex hull of its vertices (qhull via trimesh), so each
  part is convex by construction and MuJoCo's own hull of it changes nothing;
* drop degenerate (near-zero-volume) parts;
* compare the parts' total volume with the mesh's: the hull of a wall segment fills the
  chord gap of its concave side, so the total exceeds the mesh volume and grows with the
  concavity threshold (see ``CoacdParams``); outside ``VOLUME_RATIO_BAND`` we warn.

A mesh whose concavity (CoACD's own measure, :func:`concavity`) is already below the
threshold skips CoACD (``method="convex"``: the mesh's hull, one part); a CoACD error
or an empty result falls back to the object's convex hull (``method="convex_hull"``,
with a warning), so a sweep never stops on one bad mesh.

Results are content-addressed: the key hashes the mesh, every parameter, the CoACD
version and this module's post-processing version. They are kept in memory and on disk
through :mod:`harness.core.cache` (one ``.npz`` per key under ``$HARNESS_CACHE_DIR/coacd/``,
default ``~/.cache/grasp-harness/coacd/``), written atomically so concurrent sweep workers
never read half a file. A file is trusted only if it carries its own key, the mesh's hash
and volume, a SHA-256 of its arrays that matches, parts inside the mesh's bounding box and
the checks of a computed result: the parts' volume ratio equals the recorded one and lies
in ``VOLUME_RATIO_BAND`` unless that very ratio was warned about when it was computed (a
hull must be the mesh's hull); anything else (truncated, garbage, a pickle, parts moved
or scaled, another mesh's file) is recomputed and overwritten, with a
DecompositionWarning when a file was there.

Shipped parts: the real meshes in ``models/`` come with their default-parameter parts
(``models/parts/<name>.npz``, made by ``models/decompose.py``), because a cold CoACD run
on a 16k-face scan takes minutes and would dominate the test suite (models/README.md
gives the measured times). Such a file is used when, and only when, the mesh hash, the
parameters, the CoACD version and this module's format recorded in it (under its
checksum) all equal the request; any other request computes as above. ``decompose``
looks there after the memory cache and before the disk cache (``origin="shipped"``).

Visibility: CoACD takes seconds to minutes, so a run that actually computes prints a
progress line (object, faces, then parts and elapsed time; ``progress``), and every warning
of a result (volume ratio outside the band, hull fallback) is issued through the
``warnings`` module as a :class:`~harness.core.errors.DecompositionWarning` besides being
kept in ``ConvexDecomposition.warnings`` for logs and reports.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
import threading
import time
import warnings as _warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from harness.core import validate
from harness.core.cache import ArrayCache
from harness.core.errors import ConfigError, DecompositionWarning

PREPROCESS_MODES = ("auto", "on", "off")
METHODS = ("coacd", "convex_hull", "convex")
ORIGINS = ("computed", "shipped", "disk", "memory")
# Parts' total volume / mesh volume outside this band earns a warning (issue 4: "within a
# few per cent"). Below 1 means CoACD lost material (a part missing), above 1 the hulls
# bridge concavities (thin walls, holes) and the collision shape is fatter than the mesh.
VOLUME_RATIO_BAND = (0.97, 1.05)
# CoACD's volume term (cost.cpp ComputeRv): k * the radius of a ball of the volume the
# hull adds, with k = 0.3 as CoACD's own call passes it (see ``concavity``).
COACD_RV_K = 0.3
# Hull surface points sampled for the hull -> mesh distance of ``concavity``.
CONCAVITY_SAMPLES = 4000
# Parts smaller than this fraction of the mesh volume are qhull slivers, not geometry.
MIN_PART_VOLUME_FRACTION = 1e-6
# Bump when the post-processing of CoACD's output or the stored fields change: old cache
# files then miss. 2: checksum, mesh hash and bounds check (harness.core.cache).
# 3: the volume ratio is stored and checked on load (band or the recorded warning);
# the convexity test is CoACD's concavity; the input is decimated (max_input_faces).
_CACHE_FORMAT = 3
_CACHE = ArrayCache("coacd", _CACHE_FORMAT)
# Precomputed parts shipped with the models: <models dir>/parts/<model name>.npz, the same
# verified file format (the file's key is the model's name).
SHIPPED_SUBDIR = "parts"
_SHIPPED = ArrayCache(SHIPPED_SUBDIR, _CACHE_FORMAT)
# What a shipped file records besides a cache file's arrays: the request it answers.
_SHIPPED_FIELDS = ("params_json", "coacd_version", "cache_key")
_SAVED_FIELDS = ("mesh_hash", "method", "mesh_volume", "compute_s", "warnings", "n_parts",
                 "volume_ratio")
# A stored volume ratio must equal the one recomputed from the stored parts to this
# relative tolerance (the same float64 sums; only a changed part moves it).
VOLUME_RATIO_RTOL = 1e-9
# Cached parts may exceed the mesh's bounding box by this fraction of its largest extent
# (CoACD's parts are hulls of points on the surface, so they stay inside up to round-off;
# the built-ins' parts are within 2 % in test_decomposition). A file whose parts lie
# further out was moved or belongs to another mesh.
BOUNDS_TOL_REL = 0.02


@dataclass(frozen=True)
class CoacdParams:
    """CoACD settings (names as in ``coacd.run_coacd``; ranges from the CoACD README).

    Two defaults differ from CoACD's own; both were chosen by measuring the built-ins
    (one core, final report of issue 4 / docs/protocol.md):

    * ``threshold=0.03`` (CoACD: 0.05). The hull of a part that spans a concave wall arc
      of angle t at radius r fills the chord gap r^2 (t - sin t) / 2 per unit height; for
      the cup's 4 mm wall that is ~0.6 t^2 of the wall's own volume, so the volume error
      falls quadratically with part size. At 0.05 the cup's parts are 1.067 x its volume
      (28 parts) and the torus's 1.050 x (9 parts); at 0.03 they are 1.02-1.03 x
      (~45 parts) and 1.019 x (15 parts). 0.02 buys < 1 % more for 40 % more time.
      No part budget (``max_convex_hull``) by default: capping the cup at 24 parts
      put it at 1.079 x.
    * ``mcts_iterations=20`` (CoACD: 150; README range 60-2000, our floor 20) and
      ``max_input_faces=2000`` (ours: the mesh is decimated to 2,000 faces before CoACD):
      CoACD's time is its tree search, ~ iterations x the faces every cut clips, so both
      cut the time several-fold at nearly the same parts and volume (the measurements:
      docs/protocol.md, "Convex decomposition"). ``resolution`` stays at 2000: it is how
      finely CoACD measures concavity, and halving it moved the cup's parts.
    * ``preprocess_mode="auto"``: CoACD remeshes (manifold preprocessing, which can
      inflate thin walls) only when the input is not 2-manifold; the built-ins and
      repaired watertight meshes skip it ("off" gave identical parts on them).
    * ``seed`` is fixed so parts are reproducible (CoACD's search is stochastic).
    """

    threshold: float = 0.03        # CoACD concavity threshold (0.01..1)
    max_convex_hull: int = -1      # -1 = no limit
    preprocess_mode: str = "auto"  # "auto" | "on" | "off" (manifold pre-processing / remeshing)
    preprocess_resolution: int = 50
    resolution: int = 2000
    mcts_nodes: int = 20
    mcts_iterations: int = 20
    mcts_max_depth: int = 3
    merge: bool = True
    decimate: bool = False
    max_ch_vertex: int = 256
    extrude: bool = False
    seed: int = 0
    max_input_faces: int = 2000    # ours, not CoACD's: decimate larger inputs first; 0 = never

    def __post_init__(self) -> None:
        validate.real(self, "threshold", 0.01, 1.0)
        validate.integer(self, "max_convex_hull", -1, 100_000)
        if self.max_convex_hull == 0:
            raise ConfigError("max_convex_hull = 0 is out of range; allowed -1 (no limit) or "
                              "a positive number of parts")
        validate.choice(self, "preprocess_mode", PREPROCESS_MODES)
        validate.integer(self, "preprocess_resolution", 20, 100)
        validate.integer(self, "resolution", 1000, 10_000)
        validate.integer(self, "mcts_nodes", 10, 40)
        validate.integer(self, "mcts_iterations", 20, 2000)
        validate.integer(self, "mcts_max_depth", 1, 7)
        for name in ("merge", "decimate", "extrude"):
            validate.boolean(self, name)
        validate.integer(self, "max_ch_vertex", 4, 100_000)
        validate.integer(self, "seed", 0, 2**32 - 1)  # CoACD takes an unsigned int
        validate.integer(self, "max_input_faces", 0, 10_000_000)
        if 0 < self.max_input_faces < 100:
            raise ConfigError(f"max_input_faces = {self.max_input_faces} is out of range; "
                              "allowed 0 (never decimate) or at least 100 faces")


@dataclass(frozen=True, eq=False)
class ConvexDecomposition:
    """Convex parts of an object, object frame, metres.

    parts:       ((vertices (V, 3) float, faces (F, 3) int64), ...), each the exact convex
                 hull of its vertices, outward-wound, read-only arrays.
    method:      "coacd", "convex_hull" (fallback: CoACD failed) or "convex" (the mesh is
                 already convex: its hull, CoACD not run).
    mesh_volume: the object's volume, m^3 (the reference the ratio is taken against).
    origin:      "computed" (this call ran), "shipped" (models/parts), "disk" or
                 "memory" (cache hits).
    key:         content hash of (mesh, params, CoACD version), the cache file's name.
    compute_s:   wall time of the decomposition when it was computed (stored in the cache).
    """

    parts: tuple[tuple[np.ndarray, np.ndarray], ...]
    method: str
    params: CoacdParams
    mesh_volume: float
    warnings: tuple[str, ...] = ()
    origin: str = "computed"
    key: str = ""
    compute_s: float = 0.0

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.origin not in ORIGINS:
            raise ConfigError(f"origin must be one of {', '.join(ORIGINS)}, got {self.origin!r}")
        parts = []
        for v, f in self.parts:
            v = np.ascontiguousarray(v, dtype=float)
            f = np.ascontiguousarray(f, dtype=np.int64)
            v.setflags(write=False)
            f.setflags(write=False)
            parts.append((v, f))
        object.__setattr__(self, "parts", tuple(parts))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    @property
    def from_cache(self) -> bool:
        """True when this result was loaded (disk or memory), not computed by this call."""
        return self.origin != "computed"

    @property
    def n_parts(self) -> int:
        return len(self.parts)

    @functools.cached_property
    def part_volumes(self) -> np.ndarray:
        """(n_parts,) volume of each part, m^3."""
        return np.array([_closed_volume(v, f) for v, f in self.parts], dtype=float)

    @property
    def parts_volume(self) -> float:
        """Sum of the part volumes, m^3 (overlaps counted twice, as a sum of hulls)."""
        return float(self.part_volumes.sum())

    @property
    def volume_ratio(self) -> float:
        """parts_volume / mesh_volume: 1 is exact, > 1 the hulls bridge concavities."""
        return self.parts_volume / self.mesh_volume

    @property
    def n_vertices(self) -> int:
        """Total vertex count over the parts (MuJoCo's collision cost grows with it)."""
        return int(sum(len(v) for v, _ in self.parts))

    def meshes(self) -> list:
        """The parts as trimesh.Trimesh objects (copies)."""
        import trimesh
        return [trimesh.Trimesh(np.array(v), np.array(f), process=False) for v, f in self.parts]


def _closed_volume(v: np.ndarray, f: np.ndarray) -> float:
    """Volume of a closed, outward-wound triangle mesh (divergence theorem)."""
    tri = v[f]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


# ---------------------------------------------------------------------------------------
# public entry point
# ---------------------------------------------------------------------------------------
_MEMO: dict[str, ConvexDecomposition] = {}
_MEMO_LOCK = threading.Lock()


def decompose(obj, params: CoacdParams | None = None,
              progress: Callable[[str], None] | bool | None = None, *,
              cache_dir: str | Path | None = None,
              use_cache: bool = True, shipped: bool = True) -> ConvexDecomposition:
    """Convex parts of ``obj`` (an ObjectModel), from the cache when possible.

    ``progress``: where the lines about an actual CoACD run go (never on cache hits, nor
    for convex meshes, which skip CoACD): ``None`` or ``True`` prints them on stderr,
    ``False`` drops them, a callable receives each line. ``cache_dir`` overrides
    ``$HARNESS_CACHE_DIR`` (default ``~/.cache/grasp-harness``); files go to its
    ``coacd/`` subfolder. ``use_cache=False`` computes afresh and neither reads nor writes
    any cache (memory, shipped or disk). ``shipped=False`` skips the parts shipped in
    ``models/parts`` (``models/decompose.py`` uses it to make them). Warnings of a
    computed, shipped or disk-loaded result are issued as :class:`DecompositionWarning`
    (and kept in ``.warnings``).
    """
    if params is None:
        params = CoacdParams()
    if not isinstance(params, CoacdParams):
        raise ConfigError(f"params must be a CoacdParams, got {type(params).__name__}")
    key = cache_key(obj, params)
    if use_cache:
        with _MEMO_LOCK:
            hit = _MEMO.get(key)
        # (a memoised shipped result is not what shipped=False asks for)
        if hit is not None and (shipped or hit.origin != "shipped"):
            return dataclasses.replace(hit, origin="memory")
        loaded = load_shipped(obj, params, key) if shipped else None
        if loaded is None:
            loaded = _load(obj, params, key, cache_dir)
        if loaded is not None:
            with _MEMO_LOCK:
                _MEMO[key] = loaded
            _issue(loaded)
            return loaded
    result = _compute(obj, params, key, _progress_sink(progress))
    if use_cache:
        _save(result, obj, cache_dir)
        with _MEMO_LOCK:
            _MEMO[key] = result
    _issue(result)
    return result


def _progress_sink(progress) -> Callable[[str], None]:
    if progress is None or progress is True:
        return lambda line: print(line, file=sys.stderr, flush=True)
    if progress is False:
        return lambda line: None
    if not callable(progress):
        raise ConfigError(f"progress must be None, True, False or a callable, got "
                          f"{type(progress).__name__}")
    return progress


def _issue(result: ConvexDecomposition) -> None:
    """Each warning through the warnings module (the default filter shows it once)."""
    for w in result.warnings:
        _warnings.warn(w, DecompositionWarning, stacklevel=3)


def clear_memory_cache() -> None:
    """Forget the in-process results (the disk cache stays)."""
    with _MEMO_LOCK:
        _MEMO.clear()


def coacd_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("coacd")
    except PackageNotFoundError:  # pragma: no cover - coacd is a hard dependency
        return "unknown"


def cache_key(obj, params: CoacdParams) -> str:
    """Content hash of the mesh, the parameters, the CoACD version and our format."""
    return _CACHE.key(mesh=obj.mesh_hash, params=asdict(params), coacd=coacd_version())


def cache_dir_for(cache_dir: str | Path | None = None) -> Path:
    """The folder decomposition files live in (``<cache root>/coacd``)."""
    return _CACHE.folder(cache_dir)


def cache_path(key: str, cache_dir: str | Path | None = None) -> Path:
    return _CACHE.path(key, cache_dir)


# ---------------------------------------------------------------------------------------
# computation
# ---------------------------------------------------------------------------------------
def _compute(obj, params: CoacdParams, key: str,
             progress: Callable[[str], None]) -> ConvexDecomposition:
    t0 = time.perf_counter()
    mesh = obj.mesh
    mesh_volume = float(obj.volume)
    warnings: list[str] = []
    hull = _exact_hull(obj.vertices)
    # CoACD's own stopping test, applied to the whole mesh before any search: a mesh
    # whose concavity is below the threshold is its hull (one part). CoACD would cut it
    # anyway whenever its sampled estimate lands above (a 235-face carton: 15 parts).
    # Not trimesh's is_convex: it checks adjacent faces only, so two convex bodies in one
    # mesh (sharing a vertex, or apart) pass it; the volume term does not.
    if not mesh.is_watertight:
        warnings.append(f"mesh {obj.name!r} is not watertight: its mass (and the volume "
                        "the parts are compared with) comes from its convex hull")
    if concavity(obj, hull, at_least=params.threshold) < params.threshold:
        return _finish([hull], "convex", params, mesh_volume, warnings, key, t0)
    vertices, faces = _coacd_input(mesh, params)
    shrunk = f", decimated to {len(faces)}" if len(faces) < len(mesh.faces) else ""
    progress(f"CoACD: decomposing {obj.name!r} ({len(mesh.faces)} faces{shrunk}, "
             f"threshold {params.threshold:g}); the result is cached for later runs")
    try:
        raw = _run_coacd(vertices, faces, params)
        error = "" if raw else "CoACD returned no parts"
    except Exception as exc:  # CoACD's C++ errors surface as Python exceptions
        raw, error = [], f"CoACD failed ({type(exc).__name__}: {exc})"
    progress(f"CoACD: {obj.name!r} done in {time.perf_counter() - t0:.1f} s "
             f"({len(raw)} raw parts{'; ' + error if error else ''})")
    parts = []
    for v, _f in raw:
        try:
            part = _exact_hull(v)
        except Exception:  # qhull refuses flat or collinear point sets: a degenerate part
            continue
        if _closed_volume(*part) > MIN_PART_VOLUME_FRACTION * mesh_volume:
            parts.append(part)
    if raw and not parts:
        error = f"all {len(raw)} CoACD parts were degenerate (zero volume)"
    if error:
        return convex_hull_fallback(obj, params, reason=error, key=key, _t0=t0,
                                    _warnings=warnings)
    return _finish(parts, "coacd", params, mesh_volume, warnings, key, t0,
                   open_mesh=not mesh.is_watertight)


def concavity(obj, hull: tuple[np.ndarray, np.ndarray] | None = None,
              samples: int = CONCAVITY_SAMPLES, at_least: float | None = None) -> float:
    """CoACD's concavity of the whole mesh against its convex hull (CoACD's units).

    Wei et al. 2022, Eq. 4 as CoACD computes it: ``max(h_b, r_v)`` in CoACD's normalised
    frame, where the bounding box's longest side is 2, so it compares with ``threshold``.

    * ``h_b``: the Hausdorff distance between the mesh's surface and the hull's. Mesh ->
      hull is exact at the mesh's vertices and face centroids (the depth of a point under a
      convex surface is its smallest facet-plane distance); hull -> mesh is exact at the
      hull's vertices and ``samples`` even points on it (harness's TriangleIndex, no rtree).
    * ``r_v = 0.3 * (3 |V_hull - V_mesh| / 4 pi)^(1/3)`` (CoACD's ComputeRv): the radius of
      a ball of the volume the hull adds. Only for watertight meshes (an open mesh has no
      volume of its own; its mass already comes from the hull).

    ``hull``: the mesh's hull as (vertices, faces) when already computed. ``at_least``:
    return ``r_v`` alone when it is already >= this (the answer to "below the threshold?"
    is then no; the surface terms cost ~1 s on a 16k-face scan).
    """
    import trimesh
    mesh = obj.mesh
    hv, hf = hull if hull is not None else _exact_hull(obj.vertices)
    lo, hi = np.asarray(obj.bounds, dtype=float)
    scale = 2.0 / float(np.max(hi - lo))
    hull_mesh = trimesh.Trimesh(hv, hf, process=False)
    added = abs(_closed_volume(hv, hf) - float(obj.volume))
    if mesh.is_watertight and added <= 1e-9 * float(obj.volume):
        return 0.0  # the mesh is its hull
    r_v = 0.0
    if mesh.is_watertight:
        r_v = COACD_RV_K * float(np.cbrt(3.0 * added / (4.0 * np.pi))) * scale
        if at_least is not None and r_v >= at_least:
            return r_v
    # mesh -> hull: every mesh point is inside the hull, so its distance to the hull's
    # surface is its smallest facet-plane distance (blocks of points: bounded memory;
    # a hull vertex of the mesh is 0 deep and skipped)
    tri = hv[hf]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    offset = np.einsum("ij,ij->i", normal, tri[:, 0])
    verts = np.asarray(mesh.vertices, float)
    inner = np.ones(len(verts), bool)
    inner[np.unique(_hull_vertex_ids(verts, hv))] = False
    pts = np.vstack([verts[inner], np.asarray(mesh.triangles_center)])
    depth = 0.0
    for i in range(0, len(pts), 1024):
        block = offset[None, :] - pts[i:i + 1024] @ normal.T
        depth = max(depth, float(block.min(axis=1).max()))
    on_hull, _ = trimesh.sample.sample_surface_even(hull_mesh, samples, seed=0)
    _, gap, _ = obj.surface_index.closest(np.vstack([hv, on_hull]))
    return max(max(depth, float(gap.max())) * scale, r_v)


def _hull_vertex_ids(points: np.ndarray, hull_vertices: np.ndarray) -> np.ndarray:
    """Indices of ``points`` that are (bit for bit) vertices of the hull."""
    from scipy.spatial import cKDTree
    d, i = cKDTree(points).query(hull_vertices)
    return i[d == 0.0]


def _coacd_input(mesh, params: CoacdParams) -> tuple[np.ndarray, np.ndarray]:
    """The mesh CoACD gets: decimated to ``params.max_input_faces`` when larger.

    CoACD's time grows with the faces it clips in every search step; quadric decimation
    (fast-simplification) keeps the shape far inside the concavity threshold.
    """
    v = np.asarray(mesh.vertices, dtype=float)
    f = np.asarray(mesh.faces, dtype=np.int64)
    target = params.max_input_faces
    if target == 0 or len(f) <= target:
        return v, f
    import fast_simplification
    import trimesh
    # A closed input must stay closed, or CoACD remeshes it (preprocess "auto"), which
    # is slower and fattens the parts (cracker_box: docs/protocol.md). The first closed
    # result of a few growing targets goes; where none is closed (a mesh of genus > 0),
    # the full mesh.
    for grow in (1.0, 1.5, 2.0, 3.0, 4.0):
        n = int(grow * target)
        if n >= len(f):
            break
        v2, f2 = fast_simplification.simplify(v, f, target_reduction=1.0 - n / len(f))
        small = trimesh.Trimesh(v2, f2, process=True)
        if small.is_watertight or not mesh.is_watertight:
            return np.asarray(small.vertices, float), np.asarray(small.faces, np.int64)
    return v, f


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, params: CoacdParams) -> list:
    import coacd

    coacd.set_log_level("error")  # CoACD logs every iteration at "info" by default
    mesh = coacd.Mesh(np.ascontiguousarray(vertices, dtype=np.double),
                      np.ascontiguousarray(faces, dtype=np.int32))
    kwargs = asdict(params)
    kwargs.pop("max_input_faces")  # ours: applied before CoACD (_coacd_input)
    return coacd.run_coacd(mesh, **kwargs)


def convex_hull_fallback(obj, params: CoacdParams | None = None, reason: str = "",
                         key: str = "", _t0: float | None = None,
                         _warnings: list[str] | None = None) -> ConvexDecomposition:
    """The object's convex hull as its only part (what MuJoCo would do with the raw mesh).

    Used when CoACD fails; the warning says why and what it costs: concavities are
    filled, so fingertips may touch air where the hull bridges them.
    """
    params = params or CoacdParams()
    t0 = time.perf_counter() if _t0 is None else _t0
    warnings = list(_warnings or [])
    hull = _exact_hull(obj.vertices)
    warnings.append(f"convex decomposition of {obj.name!r} fell back to the convex hull"
                    f"{': ' + reason if reason else ''}; concavities are filled "
                    f"(hull/mesh volume {_closed_volume(*hull) / float(obj.volume):.3f}). "
                    "Try preprocess_mode='on' or another threshold/seed")
    return _finish([hull], "convex_hull", params, float(obj.volume), warnings,
                   key, t0, check_band=False)


def _hull_part(hull) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and outward faces of a trimesh convex hull."""
    if hull.volume < 0:  # qhull's winding is outward; guard anyway
        hull.invert()
    return np.asarray(hull.vertices, float), np.asarray(hull.faces, np.int64)


def _exact_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull (qhull via trimesh) computed in a unit-size frame, mapped back.

    trimesh merges vertices closer than an absolute 1e-8, which would collapse the hull
    of a sub-millimetre object; centring and scaling first keeps it scale-invariant.
    Raises on flat or collinear point sets (qhull refuses them).
    """
    import trimesh
    points = np.asarray(points, dtype=float)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, size = (lo + hi) / 2.0, float(np.max(hi - lo))
    if not np.isfinite(size) or size <= 0:
        raise ValueError("points span no volume")
    v, f = _hull_part(trimesh.convex.convex_hull((points - centre) / size))
    return v * size + centre, f


def _finish(parts, method: str, params: CoacdParams, mesh_volume: float,
            warnings: list[str], key: str, t0: float,
            check_band: bool = True, open_mesh: bool = False) -> ConvexDecomposition:
    result = ConvexDecomposition(parts=tuple(parts), method=method, params=params,
                                 mesh_volume=mesh_volume, warnings=tuple(warnings), key=key,
                                 compute_s=time.perf_counter() - t0)
    lo, hi = VOLUME_RATIO_BAND
    ratio = result.volume_ratio
    if check_band and not lo <= ratio <= hi:
        if ratio > hi and params.preprocess_mode == "on":
            # Remeshing at preprocess_resolution voxels thickens walls thinner than a
            # voxel (an L plate 40 um thick came out 83 x its volume at resolution 20).
            hint = ("preprocess_mode='off' or 'auto' (remeshing thickens thin walls) or a "
                    "higher preprocess_resolution, or a lower threshold")
        elif ratio > hi:
            hint = "a lower threshold (smaller parts bridge less of each concavity)"
        elif open_mesh:
            # Measured: a sphere missing its cap (1 120 faces) gave parts of 0.096 x its
            # hull with preprocess_mode 'auto' and 'on' alike (380-395 s each): CoACD
            # follows the open surface, a shell. Its outside still matches the mesh.
            hint = ("closing the mesh's holes in the file: CoACD decomposed its open "
                    "surface into a thin shell (preprocess_mode='on' does not close it)")
        else:
            hint = "preprocess_mode='on' or 'off' (CoACD may have lost material)"
        object.__setattr__(result, "warnings", result.warnings + (
            f"convex parts' volume is {ratio:.3f} x the mesh volume (outside "
            f"[{lo}, {hi}]); try {hint}",))
    return result


# ---------------------------------------------------------------------------------------
# disk cache (harness.core.cache): no pickles, atomic replace, checksum, checked content
# ---------------------------------------------------------------------------------------
def _part_arrays(result: ConvexDecomposition, obj) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {
        "mesh_hash": np.array(obj.mesh_hash),
        "method": np.array(result.method),
        "mesh_volume": np.array(result.mesh_volume),
        "compute_s": np.array(result.compute_s),
        "warnings": np.array(result.warnings, dtype=str).reshape(-1),
        "n_parts": np.array(result.n_parts),
        "volume_ratio": np.array(result.volume_ratio),
    }
    for i, (v, f) in enumerate(result.parts):
        arrays[f"v{i}"] = v
        arrays[f"f{i}"] = f
    return arrays


def _save(result: ConvexDecomposition, obj, cache_dir: str | Path | None) -> bool:
    return _CACHE.save(result.key, _part_arrays(result, obj), cache_dir)


def _checker(obj, extra: tuple[str, ...] = ()) -> Callable[[dict[str, np.ndarray]], None]:
    """Validation of a stored decomposition against ``obj`` (raises ValueError).

    The checks a computed result passes, redone on the stored parts: they lie inside the
    mesh's bounding box, and their volume ratio is the one recorded and either inside
    ``VOLUME_RATIO_BAND`` or the very ratio a warning recorded when it was computed (so a
    genuinely out-of-band result is not recomputed on every load); a hull ("convex",
    "convex_hull") must be the mesh's hull. Parts scaled or swapped under a recomputed
    checksum fail here, which a checksum alone cannot catch.
    """
    box = np.asarray(obj.bounds, dtype=float)
    slack = BOUNDS_TOL_REL * float(np.max(box[1] - box[0]))

    def check(z: dict[str, np.ndarray]) -> None:
        if str(z["mesh_hash"]) != obj.mesh_hash:
            raise ValueError(f"made for mesh {z['mesh_hash']}, not {obj.mesh_hash}")
        vol = float(z["mesh_volume"])
        if not abs(vol - float(obj.volume)) <= 1e-9 * float(obj.volume):
            raise ValueError(f"mesh volume {vol} != {float(obj.volume)}")
        n = int(z["n_parts"])
        if n < 1 or sorted(z) != sorted(
                [*_SAVED_FIELDS, *extra] + [f"{c}{i}" for i in range(n) for c in "vf"]):
            raise ValueError("unexpected arrays")
        total = 0.0
        for i in range(n):
            v, f = z[f"v{i}"], z[f"f{i}"]
            if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 \
                    or not np.issubdtype(f.dtype, np.integer) or len(f) < 4 \
                    or not np.all(np.isfinite(v)) or f.min() < 0 or f.max() >= len(v):
                raise ValueError(f"malformed part {i}")
            if np.any(v < box[0] - slack) or np.any(v > box[1] + slack):
                raise ValueError(f"part {i} lies outside the mesh's bounding box")
            total += _closed_volume(v, f.astype(np.int64))
        ratio, stored = total / vol, float(z["volume_ratio"])
        if not abs(ratio - stored) <= VOLUME_RATIO_RTOL * abs(stored):
            raise ValueError(f"parts' volume ratio {ratio:.6f} != the recorded {stored:.6f}")
        method = str(z["method"])
        if method in ("convex", "convex_hull"):
            hull = _closed_volume(*_exact_hull(obj.vertices)) / vol
            if not abs(ratio - hull) <= 1e-6 * hull:
                raise ValueError(f"a {method!r} part of {ratio:.4f} x the mesh volume is not "
                                 f"the mesh's hull ({hull:.4f} x)")
            return
        lo, hi = VOLUME_RATIO_BAND
        warned = any(str(w).startswith(f"convex parts' volume is {stored:.3f} x")
                     for w in z["warnings"])
        if not lo <= ratio <= hi and not warned:
            raise ValueError(f"parts' volume is {ratio:.3f} x the mesh volume, outside "
                             f"[{lo}, {hi}], and no warning of it was recorded")

    return check


def _from_arrays(z: dict[str, np.ndarray], params: CoacdParams, key: str,
                 origin: str) -> ConvexDecomposition | None:
    try:
        n = int(z["n_parts"])
        return ConvexDecomposition(
            parts=tuple((z[f"v{i}"], z[f"f{i}"]) for i in range(n)),
            method=str(z["method"]), params=params, mesh_volume=float(z["mesh_volume"]),
            warnings=tuple(str(w) for w in z["warnings"]), origin=origin, key=key,
            compute_s=float(z["compute_s"]))
    except ConfigError:  # an unknown method name: not one of ours
        return None


def _load(obj, params: CoacdParams, key: str,
          cache_dir: str | Path | None) -> ConvexDecomposition | None:
    """The disk-cache file of ``key`` if it passes every check; a failing file warns."""
    from harness.core.errors import CacheError
    if not _CACHE.path(key, cache_dir).is_file():
        return None
    try:
        z = _CACHE.read(key, cache_dir, _checker(obj))
    except CacheError as exc:
        _warnings.warn(f"cached convex parts ignored (recomputing): {exc}",
                       DecompositionWarning, stacklevel=4)
        return None
    return _from_arrays(z, params, key, "disk")


# ---------------------------------------------------------------------------------------
# parts shipped with the models (models/parts/<name>.npz, made by models/decompose.py)
# ---------------------------------------------------------------------------------------
def params_json(params: CoacdParams) -> str:
    """The parameters as canonical JSON (sorted keys), as a shipped file records them."""
    return json.dumps(asdict(params), sort_keys=True)


def shipped_dir(models_dir: str | Path | None = None) -> Path:
    """The folder of shipped parts: ``<models dir>/parts`` (harness.geometry.models)."""
    if models_dir is None:
        from harness.geometry.models import MODELS_DIR
        models_dir = MODELS_DIR
    return Path(models_dir) / SHIPPED_SUBDIR


def shipped_path(name: str, models_dir: str | Path | None = None) -> Path:
    """Where the shipped parts of model ``name`` live (whether or not they exist)."""
    return _SHIPPED.path(name, Path(models_dir) if models_dir is not None
                         else shipped_dir().parent)


def _shipped_name_ok(name: str) -> bool:
    return bool(name) and all(ch.isalnum() or ch in "_-" for ch in name)


def read_shipped(name: str, models_dir: str | Path | None = None) -> dict[str, np.ndarray]:
    """The verified arrays of a shipped file (checksum, kind, format); raises CacheError.

    Says nothing about whether the file fits a request: see :func:`load_shipped`.
    """
    root = Path(models_dir) if models_dir is not None else shipped_dir().parent
    return _SHIPPED.read(name, root)


def load_shipped(obj, params: CoacdParams, key: str | None = None,
                 models_dir: str | Path | None = None) -> ConvexDecomposition | None:
    """The shipped parts of ``obj`` when they answer exactly this request, else None.

    Used only when the file's recorded mesh hash, parameters and CoACD version equal
    ``obj.mesh_hash``, ``params`` and the installed CoACD's (its format version is
    checked by the reader); the parts are then validated like a disk-cache file (mesh
    volume, bounds). A file that does not match is silently ignored (the request is
    another one); a damaged file earns a DecompositionWarning and is ignored.
    """
    from harness.core.errors import CacheError

    name = str(obj.name)
    if not _shipped_name_ok(name):
        return None
    path = shipped_path(name, models_dir)
    if not path.is_file():
        return None
    key = key or cache_key(obj, params)
    try:
        z = read_shipped(name, models_dir)
    except CacheError as exc:
        _warnings.warn(f"shipped convex parts ignored (computing instead): {exc}",
                       DecompositionWarning, stacklevel=3)
        return None
    try:
        same = (str(z["mesh_hash"]) == obj.mesh_hash
                and str(z["params_json"]) == params_json(params)
                and str(z["coacd_version"]) == coacd_version())
    except KeyError:
        same = False
    if not same:
        return None
    try:
        _checker(obj, _SHIPPED_FIELDS)(z)
    except ValueError as exc:
        _warnings.warn(f"shipped convex parts {path} ignored (computing instead): {exc}",
                       DecompositionWarning, stacklevel=3)
        return None
    return _from_arrays({k: v for k, v in z.items() if k not in _SHIPPED_FIELDS},
                        params, key, "shipped")


def write_shipped(result: ConvexDecomposition, obj, models_dir: str | Path) -> Path:
    """Write ``result`` (parts of ``obj`` at ``result.params``) as ``obj``'s shipped file.

    The file records the request it answers (mesh hash, parameters as canonical JSON,
    CoACD version, the cache key) under the cache format's checksum.
    """
    from harness.core.errors import OutputError

    name = str(obj.name)
    if not _shipped_name_ok(name):
        raise ConfigError(f"model name {name!r} is not a simple file name")
    if result.key != cache_key(obj, result.params):
        raise ConfigError(f"the decomposition's key {result.key!r} is not this object's "
                          f"at its parameters")
    from harness.core.cache import arrays_sha256
    from harness.core.io import write_with

    arrays = _part_arrays(result, obj)
    for i in range(result.n_parts):  # a part has at most max_ch_vertex vertices: int32
        arrays[f"f{i}"] = arrays[f"f{i}"].astype(np.int32)
    arrays["params_json"] = np.array(params_json(result.params))
    arrays["coacd_version"] = np.array(coacd_version())
    arrays["cache_key"] = np.array(result.key)
    # harness.core.cache's file layout (read back by ArrayCache.read), compressed: these
    # files live in the repository (about 3 x smaller than np.savez's)
    data = dict(arrays)
    data.update({"__kind__": np.array(_SHIPPED.kind), "__version__": np.array(_SHIPPED.version),
                 "__key__": np.array(name), "__sha256__": np.array(arrays_sha256(arrays))})
    path = shipped_path(name, models_dir)

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **data)

    try:
        write_with(path, writer)
    except OutputError as exc:
        raise OutputError(f"could not write {path}: {exc}") from exc
    read_shipped(name, models_dir)  # the reader accepts what was written
    return path
