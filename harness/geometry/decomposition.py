"""decompose: an object's mesh as convex parts (CoACD), computed once and stored.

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

Stored results (memory, the parts shipped with the models, the disk cache) come from
:mod:`harness.geometry.parts_cache`; ``decompose`` looks in memory, then at the shipped
parts (``origin="shipped"``), then on disk, and computes only when none answers.

Visibility: CoACD takes seconds to minutes, so a run that actually computes prints a
progress line (object, faces, then parts and elapsed time; ``progress``), and every warning
of a result (volume ratio outside the band, hull fallback) is issued through the
``warnings`` module as a :class:`~harness.core.errors.DecompositionWarning` besides being
kept in ``ConvexDecomposition.warnings`` for logs and reports.
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import time
import warnings as _warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from harness.core import validate
from harness.core.errors import ConfigError, DecompositionWarning
from harness.core.params import check, param
from harness.geometry import parts_cache
from harness.geometry.concavity import closed_volume, concavity, exact_hull
from harness.geometry.convex_parts import VOLUME_RATIO_BAND, ConvexDecomposition

PREPROCESS_MODES = ("auto", "on", "off")
# Parts smaller than this fraction of the mesh volume are qhull slivers, not geometry.
MIN_PART_VOLUME_FRACTION = 1e-6


@dataclass(frozen=True)
class CoacdParams:
    """CoACD settings (names as in ``coacd.run_coacd``; ranges from the CoACD README).

    Some defaults differ from CoACD's own, each chosen by measuring the built-ins and the
    shipped models (docs/protocol.md, "Convex decomposition", has the numbers):

    * ``threshold=0.03`` (CoACD: 0.05). The hull of a part that spans a concave wall arc
      of angle t at radius r fills the chord gap r^2 (t - sin t) / 2 per unit height; for
      the cup's 4 mm wall that is ~0.6 t^2 of the wall's own volume, so the volume error
      falls quadratically with part size: 0.05 puts the cup and the torus outside
      ``VOLUME_RATIO_BAND``, a lower threshold buys little for much more time. No part
      budget (``max_convex_hull``) by default: capping the cup's parts put it outside too.
    * ``mcts_iterations=20`` (CoACD: 150; README range 60-2000, our floor 20) and
      ``max_input_faces=2000`` (ours: the mesh is decimated to 2,000 faces before CoACD):
      CoACD's time is its tree search, ~ iterations x the faces every cut clips, so both
      cut the time several-fold at nearly the same parts and volume. ``resolution`` stays
      at 2000: it is how finely CoACD measures concavity, and halving it moved the cup's
      parts.
    * ``preprocess_mode="auto"``: CoACD remeshes (manifold preprocessing, which can
      inflate thin walls) only when the input is not 2-manifold; the built-ins and
      repaired watertight meshes skip it ("off" gave identical parts on them).
    * ``seed`` is fixed so parts are reproducible (CoACD's search is stochastic).
    """

    SECTION = "decomposition"
    threshold: float = param(0.03, "CoACD concavity threshold", lo=0.01, hi=1.0)
    max_convex_hull: int = param(-1, "most parts (-1: no limit)",
                                 allowed="-1 or an integer in [1, 100000]")
    preprocess_mode: str = param("auto", "manifold pre-processing (remeshing)",
                                 choices=PREPROCESS_MODES)
    preprocess_resolution: int = param(50, "pre-processing resolution", lo=20, hi=100)
    resolution: int = param(2000, "concavity sampling resolution", lo=1000, hi=10_000)
    mcts_nodes: int = param(20, "tree search: child nodes", lo=10, hi=40)
    mcts_iterations: int = param(20, "tree search: iterations", lo=20, hi=2000)
    mcts_max_depth: int = param(3, "tree search: depth", lo=1, hi=7)
    merge: bool = param(True, "merge parts where the result stays convex enough")
    decimate: bool = param(False, "CoACD's own decimation of each part")
    max_ch_vertex: int = param(256, "vertices per part (with decimate)", lo=4, hi=100_000)
    extrude: bool = param(False, "extrude the parts' faces")
    seed: int = param(0, "CoACD's random seed (its search is stochastic)", lo=0,
                      hi=2**32 - 1)
    max_input_faces: int = param(2000, "ours: decimate a larger mesh to this many faces "
                                 "before CoACD (0: never)",
                                 allowed="0 or an integer in [100, 10000000]")

    def __post_init__(self) -> None:
        check(self)
        validate.integer(self, "max_convex_hull", -1, 100_000)
        if self.max_convex_hull == 0:
            raise ConfigError("max_convex_hull = 0 is out of range; allowed -1 (no limit) or "
                              "a positive number of parts")
        validate.integer(self, "max_input_faces", 0, 10_000_000)
        if 0 < self.max_input_faces < 100:
            raise ConfigError(f"max_input_faces = {self.max_input_faces} is out of range; "
                              "allowed 0 (never decimate) or at least 100 faces")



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
    key = parts_cache.cache_key(obj, params)
    if use_cache:
        with _MEMO_LOCK:
            hit = _MEMO.get(key)
        # (a memoised shipped result is not what shipped=False asks for)
        if hit is not None and (shipped or hit.origin != "shipped"):
            return dataclasses.replace(hit, origin="memory")
        loaded = parts_cache.load_shipped(obj, params, key) if shipped else None
        if loaded is None:
            loaded = parts_cache.load_cached(obj, params, key, cache_dir)
        if loaded is not None:
            with _MEMO_LOCK:
                _MEMO[key] = loaded
            _issue(loaded)
            return loaded
    result = _compute(obj, params, key, _progress_sink(progress))
    if use_cache:
        parts_cache.save_cached(result, obj, cache_dir)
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



def _compute(obj, params: CoacdParams, key: str,
             progress: Callable[[str], None]) -> ConvexDecomposition:
    t0 = time.perf_counter()
    mesh = obj.mesh
    mesh_volume = float(obj.volume)
    warnings: list[str] = []
    hull = exact_hull(obj.vertices)
    # CoACD's own stopping test, applied to the whole mesh before any search: a mesh
    # whose concavity is below the threshold is its hull (one part). CoACD would cut it
    # anyway whenever its sampled estimate lands above (docs/protocol.md).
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
            part = exact_hull(v)
        except Exception:  # qhull refuses flat or collinear point sets: a degenerate part
            continue
        if closed_volume(*part) > MIN_PART_VOLUME_FRACTION * mesh_volume:
            parts.append(part)
    if raw and not parts:
        error = f"all {len(raw)} CoACD parts were degenerate (zero volume)"
    if error:
        return convex_hull_fallback(obj, params, reason=error, key=key, _t0=t0,
                                    _warnings=warnings)
    return _finish(parts, "coacd", params, mesh_volume, warnings, key, t0,
                   open_mesh=not mesh.is_watertight)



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
    return _interruptible(coacd.run_coacd, mesh, **kwargs)


def _interruptible(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, with the main thread's signal handlers live meanwhile.

    CoACD's search (seconds to minutes) is one ctypes call: it releases the GIL but does
    not return to the interpreter, which runs Python signal handlers only in the main
    thread between bytecodes, so Ctrl-C or SIGTERM would wait for the whole search. In
    the main thread the call therefore runs in a daemon thread while the main thread
    waits for it in short slices: between two, the interpreter runs a pending handler,
    whose exception (Ctrl-C, harness.core.errors.Interrupted) propagates at once; the
    abandoned search runs on in its thread, its result dropped, until it or the process
    ends (a command exits at once). (One unbounded wait is not enough: a signal
    the kernel hands to another thread, as it does with the second of two signals in a
    row, does not wake the main thread from it.) The same call on the same arrays, so
    the parts are the same. Off the main thread (Dask's task threads) no handler could
    run anyway: a direct call.
    """
    if threading.current_thread() is not threading.main_thread():
        return fn(*args, **kwargs)
    done = threading.Event()
    out: dict = {}

    def target() -> None:
        try:
            out["value"] = fn(*args, **kwargs)
        except BaseException as exc:  # re-raised in the caller's thread
            out["error"] = exc
        finally:
            done.set()

    threading.Thread(target=target, name="coacd", daemon=True).start()
    while not done.wait(0.1):
        pass
    if "error" in out:
        raise out["error"]
    return out["value"]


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
    hull = exact_hull(obj.vertices)
    warnings.append(f"convex decomposition of {obj.name!r} fell back to the convex hull"
                    f"{': ' + reason if reason else ''}; concavities are filled "
                    f"(hull/mesh volume {closed_volume(*hull) / float(obj.volume):.3f}). "
                    "Try preprocess_mode='on' or another threshold/seed")
    return _finish([hull], "convex_hull", params, float(obj.volume), warnings,
                   key, t0, check_band=False)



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
            # CoACD follows an open surface, so its parts are a thin shell whatever the
            # preprocess_mode (docs/protocol.md); the outside still matches the mesh.
            hint = ("closing the mesh's holes in the file: CoACD decomposed its open "
                    "surface into a thin shell (preprocess_mode='on' does not close it)")
        else:
            hint = "preprocess_mode='on' or 'off' (CoACD may have lost material)"
        object.__setattr__(result, "warnings", result.warnings + (
            f"convex parts' volume is {ratio:.3f} x the mesh volume (outside "
            f"[{lo}, {hi}]); try {hint}",))
    return result
