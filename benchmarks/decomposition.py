"""Decomposition benchmark (the CoACD-time issue): old vs new parts, time and fidelity.

"old" is the decomposition as it was before the issue: the full mesh to CoACD with the
previous defaults (mcts_iterations 60, resolution 2000, preprocess_resolution 50, no
input decimation) and convex only when the hull's volume is within 1e-3 of the mesh's.
"new" is ``decompose(obj)`` at the current ``CoacdParams()``: CoACD's concavity test on the
whole mesh first (its hull when below the threshold, no search), the input decimated to
``max_input_faces``, the lower search budget. Both are cold (no cache of any kind).

Printed per object and variant: wall seconds (median of ``--runs`` runs, each in this
process one after the other, so old and new share the machine's load; the ratio
old/new is the figure to quote on a loaded machine), parts, the parts' volume / the
mesh's (for an open mesh, its hull's: the loader's convention), and the largest and the
99th-percentile distance of the collision surface (the boundary of the union of the
parts that a 5 mm fingertip touches; 4000 even samples) from the mesh surface (exact
closest points, harness's TriangleIndex), in mm and as a fraction of the bounding
diagonal.

    nice python benchmarks/decomposition.py [--objects duck,carton,cup,mug]
        [--runs 3] [--only new|old] [--models]
    nice python benchmarks/decomposition.py --sweep [experiments/models.toml]

Objects: built-ins, shipped models (``--models`` adds all twelve), and two meshes built
here: ``duck`` (a 4,212-face blob with a head, a neck, a tail and dented sides, 12.5 cm)
and ``carton`` (a 7 x 7 x 19 cm box, each face dented 0.25 % inward, ~235 faces: nearly
convex).

``--sweep [TOML]`` (default experiments/models.toml) instead runs that sweep twice
through ``harness run`` (2 workers, a fresh HARNESS_CACHE_DIR): once at the old
parameters (``[decomposition]`` max_input_faces = 0, mcts_iterations = 60: CoACD runs
cold there, minutes on the scans) and once at the new defaults (the shipped parts), the
same seeds otherwise. Per object it prints the settle rate (grasps disturbed / shaken),
the hold rate among the settled grasps' trials and end to end, each with a 95 %
bootstrap CI over grasps (harness.core.stats.cluster_bootstrap_ci), and whether
the new figure lies inside the old one's CI.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DEFAULT_OBJECTS = ("duck", "carton", "l_shape", "cup", "torus")


# ---- test meshes built here ---------------------------------------------------------------
def duck_mesh(faces: int = 4212):
    """A duck-like blob: an ellipsoid body with a head, a beak, a tail and two dents."""
    import fast_simplification
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=5)
    u = m.vertices / np.linalg.norm(m.vertices, axis=1, keepdims=True)

    def bump(centre, width):
        c = np.asarray(centre, float) / np.linalg.norm(centre)
        return np.exp(-np.sum((u - c) ** 2, axis=1) / width)

    r = (1 + 0.55 * bump([0.6, 0, 0.8], 0.12) + 0.35 * bump([1, 0, 0.35], 0.02)
         - 0.12 * bump([0, 0.9, 0.3], 0.05) - 0.12 * bump([0, -0.9, 0.3], 0.05)
         + 0.25 * bump([-1, 0, 0.3], 0.05))
    v = u * r[:, None] * [0.05, 0.035, 0.03]
    v2, f2 = fast_simplification.simplify(v, m.faces, target_reduction=1 - faces / len(m.faces))
    return trimesh.Trimesh(v2, f2, process=True)


def carton_mesh(dent: float = 0.0025, faces: int = 235):
    """A 7 x 7 x 19 cm box whose faces are dented inward by ``dent`` x the unit size."""
    import fast_simplification
    import trimesh
    m = trimesh.creation.box([1, 1, 1]).subdivide_to_size(0.2)
    v = m.vertices.copy()
    for ax in range(3):
        on = np.abs(np.abs(v[:, ax]) - 0.5) < 1e-9
        others = [a for a in range(3) if a != ax]
        depth = dent * np.exp(-np.sum(v[:, others] ** 2, axis=1) / 0.05)
        v[on, ax] -= np.sign(v[on, ax]) * depth[on]
    v = v * [0.07, 0.07, 0.19]
    reduction = max(0.0, 1 - faces / len(m.faces))
    v2, f2 = fast_simplification.simplify(v, m.faces, target_reduction=reduction)
    return trimesh.Trimesh(v2, f2, process=True)


def load(name: str):
    from harness.geometry.loading import load_object, mesh_from_arrays
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the loader's repair notes on scans
        if name in ("duck", "carton"):
            m = duck_mesh() if name == "duck" else carton_mesh()
            return mesh_from_arrays(name, m.vertices, m.faces)
        return load_object(name)


# ---- the two variants -------------------------------------------------------------------
def old_decompose(obj):
    """The decomposition as computed before the issue (see the module docstring)."""
    import harness.geometry.decomposition as dec
    from harness.geometry.concavity import closed_volume, exact_hull
    params = dec.CoacdParams(max_input_faces=0, mcts_iterations=60, resolution=2000,
                             preprocess_resolution=50)
    t0 = time.perf_counter()
    hull = exact_hull(obj.vertices)
    mesh_volume = float(obj.volume)
    if obj.mesh.is_watertight and abs(closed_volume(*hull) - mesh_volume) \
            <= 1e-3 * mesh_volume:
        return dec._finish([hull], "convex", params, mesh_volume, [], "", t0)
    raw = dec._run_coacd(np.asarray(obj.mesh.vertices, float), np.asarray(obj.mesh.faces),
                         params)
    parts = []
    for v, _ in raw:
        try:
            part = exact_hull(v)
        except Exception:
            continue
        if closed_volume(*part) > dec.MIN_PART_VOLUME_FRACTION * mesh_volume:
            parts.append(part)
    return dec._finish(parts, "coacd", params, mesh_volume, [], "", t0)


def new_decompose(obj):
    from harness.geometry.decomposition import decompose
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the band warnings are in the table
        return decompose(obj, progress=False, use_cache=False)


def surface_distance(obj, d, n: int = 4000) -> tuple[float, float]:
    """(max, 99th percentile) distance (m) of the parts' union boundary from the mesh.

    Points a fingertip (HandConfig's radius) can touch: with no clearance the faces two
    parts share along a CoACD cut count as boundary, and they lie inside the object.
    """
    from harness.geometry.collision import collision_surface_samples
    from harness.sim.hand import HandConfig
    pts, _ = collision_surface_samples(d.parts, n, "even", seed=0,
                                       clearance_m=HandConfig().fingertip_radius_m)
    _, dist, _ = obj.surface_index.closest(pts)
    return float(dist.max()), float(np.percentile(dist, 99))


def measure(obj, fn, runs: int) -> dict:
    times, d = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        d = fn(obj)
        times.append(time.perf_counter() - t0)
    dmax, d99 = surface_distance(obj, d)
    return {"s": statistics.median(times), "parts": d.n_parts, "method": d.method,
            "ratio": d.volume_ratio, "dmax_mm": dmax * 1e3, "d99_mm": d99 * 1e3,
            "dmax_rel": dmax / float(np.linalg.norm(np.ptp(obj.bounds, axis=0)))}


# ---- fidelity: the same sweep with the old and the new parts --------------------------
OLD_DECOMPOSITION = "max_input_faces = 0\nmcts_iterations = 60\n"


def _run_sweep(config: Path, out: Path, extra: str, cache: Path) -> Path:
    import os
    import subprocess
    text = config.read_text()
    if extra:
        import re
        if not re.search(r"^\[decomposition\]", text, flags=re.M):
            text += "\n[decomposition]\n"
        text = re.sub(r"^\[decomposition\][^\n]*\n", lambda m: m.group(0) + extra, text,
                      count=1, flags=re.M)
    cfg = out.with_suffix(".toml")
    cfg.write_text(text)
    env = dict(os.environ, HARNESS_CACHE_DIR=str(cache))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(cfg), "--output",
                           str(out), "--workers", "2", "--no-report", "--quiet", "--yes"],
                          cwd=REPO, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"harness run {cfg} failed:\n{proc.stderr[-3000:]}")
    print(f"  {out.name}: {time.perf_counter() - t0:.0f} s wall", flush=True)
    return out


def _rates(folder: Path, rng) -> dict[str, dict[str, tuple[float, float, float]]]:
    """Per object: settle rate, hold | settled, hold end to end, each (value, lo, hi)."""
    import pandas as pd

    from harness.core.stats import cluster_bootstrap_ci
    from harness.report.fidelity import grasp_outcomes
    trials = pd.read_csv(folder / "trials.csv")
    grasps = pd.read_csv(folder / "grasps.csv") if (folder / "grasps.csv").is_file() else None
    units = grasp_outcomes(trials, grasps)
    out = {}
    for name, u in units.groupby("object", sort=False):
        settled = u["settled"].to_numpy(bool)
        n_tr, n_held = u["trials"].to_numpy(float), u["trials_held"].to_numpy(float)
        # a grasp that never settled counts as that many trials, none held
        per = float(np.median(n_tr[settled])) if settled.any() else 12.0

        def est(k, n):
            return (float(k.sum() / n.sum()) if n.sum() else float("nan"),
                    *cluster_bootstrap_ci(k, n, rng))

        out[str(name)] = {
            "settle": est(settled.astype(float), np.ones(len(u))),
            "hold|settled": est(n_held[settled], n_tr[settled]),
            "hold": est(np.where(settled, n_held, 0.0), np.where(settled, n_tr, per)),
        }
    return out


def fidelity(config: Path) -> int:
    import tempfile

    from harness.core.stats import seeded_rng
    with tempfile.TemporaryDirectory(prefix="decomp-sweep-") as tmp:
        tmp = Path(tmp)
        print(f"sweep {config} at the old and the new CoACD parameters (2 workers)", flush=True)
        old = _run_sweep(config, tmp / "old", OLD_DECOMPOSITION, tmp / "cache")
        new = _run_sweep(config, tmp / "new", "", tmp / "cache")
        ro, rn = _rates(old, seeded_rng("decomp-old")), _rates(new, seeded_rng("decomp-new"))
    print(f"{'object':16s} {'figure':13s} {'old [95% CI]':>22s} {'new [95% CI]':>22s}  "
          "new in old CI")
    for name in ro:
        for fig in ("settle", "hold|settled", "hold"):
            o, n = ro[name][fig], rn.get(name, {}).get(fig, (float("nan"),) * 3)
            inside = o[1] <= n[0] <= o[2]
            print(f"{name:16s} {fig:13s} {o[0]:6.3f} [{o[1]:.3f}, {o[2]:.3f}]   "
                  f"{n[0]:6.3f} [{n[1]:.3f}, {n[2]:.3f}]  {'yes' if inside else 'NO'}",
                  flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default=",".join(DEFAULT_OBJECTS),
                    help="comma-separated built-ins, shipped models, duck, carton")
    ap.add_argument("--models", action="store_true", help="add every shipped model")
    ap.add_argument("--runs", type=int, default=3, help="cold runs per variant (median)")
    ap.add_argument("--only", choices=("new", "old"), default=None,
                    help="measure one variant (the old one takes minutes per scan)")
    ap.add_argument("--sweep", nargs="?", const=str(REPO / "experiments" / "models.toml"),
                    default=None, metavar="TOML",
                    help="compare a sweep's settle / hold rates with old vs new parts")
    args = ap.parse_args(argv)
    if args.sweep:
        return fidelity(Path(args.sweep))
    names = [n for n in args.objects.split(",") if n]
    if args.models:
        from harness.geometry.models import model_names
        names += [n for n in model_names() if n not in names]
    variants = {"old": old_decompose, "new": new_decompose}
    if args.only:
        variants = {args.only: variants[args.only]}
    print(f"cold decompositions, median of {args.runs} run(s) each, one process; "
          "distances: collision surface -> mesh", flush=True)
    head = (f"{'object':16s} {'faces':>6s} {'var':4s} {'s':>7s} {'parts':>5s} "
            f"{'method':11s} {'vol.ratio':>9s} {'max mm':>7s} {'p99 mm':>7s} {'max/diag':>8s}")
    print(head)
    print("-" * len(head), flush=True)
    rows = {}
    for name in names:
        obj = load(name)
        for var, fn in variants.items():
            r = measure(obj, fn, args.runs)
            rows[name, var] = r
            print(f"{name:16s} {obj.face_count:6d} {var:4s} {r['s']:7.2f} {r['parts']:5d} "
                  f"{r['method']:11s} {r['ratio']:9.4f} {r['dmax_mm']:7.2f} {r['d99_mm']:7.2f} "
                  f"{r['dmax_rel']:8.4f}", flush=True)
        if len(variants) == 2:
            o, n = rows[name, "old"], rows[name, "new"]
            print(f"{'':16s} old/new time {o['s'] / n['s']:.1f} x", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
