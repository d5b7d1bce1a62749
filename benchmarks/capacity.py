"""Circular-cone capacity benchmark: the IPM vs the column-generation reference.

Grasps: per object, the planner's (``uniform``, the shake benchmark's plan: force closure
with eps_L1 >= 0.02) and random 4-sample grasps (force closure or not, so directions of
capacity 0 are included). Directions: the 12 signed axes (what ``harness shake`` uses per
grasp). For each model (l1, linf), in the same run on the same grasps x directions:

* ms per grasp x direction of ``capacity_bracket(..., "circular")`` with
  ``method="ipm"`` (default) and ``method="column_generation"`` (the reference, the code
  before the IPM), median of R runs, and their ratio;
* the same with :func:`harness.analytic.capacity.circular_capacities`: one call per object
  for all its grasps x directions x both models (ms per grasp x direction x model);
* CPU ms of this process beside the wall-clock ones (a loaded shared machine inflates the
  wall clock, not the CPU time);
* agreement: the largest |ipm - reference| / max(reference, 1e-9) and the number of
  directions where the two certified brackets do not intersect (must be 0), of
  capacity-0 directions, and of directions the IPM did not certify itself (the fallback).

Then (``--shake N``, N planned grasps per object; 0 skips it) the shake throughput of
benchmarks/shake.py's first line (step trials, default ShakeConfig: 3 magnitudes x 12 axes,
all four capacity columns) with the circular columns by the IPM and, in the same run,
interleaved, by column generation (the code before the IPM: ``direction_capacity`` is
swapped for a wrapper that calls ``capacity_bracket(..., method="column_generation")``
for circular cones), and with ``capacities=()`` (simulation only); trials/s wall and per
CPU-second of this process, median of R runs (after one warm-up run, dropped).

Target: <= 1 ms per grasp x direction.

    python benchmarks/capacity.py [--objects box,l_shape,cup] [--grasps 4] [--random 4]
                                  [--runs 3] [--shake 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _grasps(obj, planned: int, random: int):
    """(points, normals) lists: planner FC grasps, then random surface-sample grasps."""
    from shake import _planned_fc
    gs = _planned_fc(obj, planned)
    out = [(gs.points[g], gs.normals[g]) for g in range(len(gs))]
    s = obj.surface_samples(300)
    rng = np.random.default_rng(0)
    for _ in range(random):
        idx = rng.choice(len(s.points), 4, replace=False)
        out.append((s.points[idx], s.normals[idx]))
    return out


def main() -> None:
    from harness.analytic.capacity import _circular_ipm, capacity_bracket, circular_capacities
    from harness.geometry.loading import load_object

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default="box,l_shape,cup")
    ap.add_argument("--grasps", type=int, default=4, help="planner grasps per object")
    ap.add_argument("--random", type=int, default=4, help="random grasps per object")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--shake", type=int, default=2,
                    help="planned grasps per object for the shake throughput (0: skip)")
    args = ap.parse_args()
    dirs = np.vstack([np.eye(6), -np.eye(6)])
    mu = 0.5
    cases = []
    for name in args.objects.split(","):
        obj = load_object(name)
        cases += [(obj, p, n) for p, n in _grasps(obj, args.grasps, args.random)]
    print(f"{len(cases)} grasps x {len(dirs)} directions, mu {mu}, objects {args.objects}")
    per = len(cases) * len(dirs)
    for model in ("l1", "linf"):
        times = {"ipm": [], "column_generation": []}
        cpu = {"ipm": [], "column_generation": []}
        vals = {}
        for _ in range(args.runs):
            for method in times:
                t0, c0 = time.perf_counter(), time.process_time()
                vals[method] = [capacity_bracket(p, n, o.center_mass, o.rho, mu, dirs, model,
                                                 "circular", method=method) for o, p, n in cases]
                times[method].append((time.perf_counter() - t0) * 1e3 / per)
                cpu[method].append((time.process_time() - c0) * 1e3 / per)
        lo_i = np.concatenate([v[0] for v in vals["ipm"]])
        hi_i = np.concatenate([v[1] for v in vals["ipm"]])
        lo_r = np.concatenate([v[0] for v in vals["column_generation"]])
        hi_r = np.concatenate([v[1] for v in vals["column_generation"]])
        dev = np.max(np.abs(lo_i - lo_r) / np.maximum(lo_r, 1e-9))
        apart = int(np.sum((lo_i > hi_r * (1 + 1e-9) + 1e-12)
                           | (lo_r > hi_i * (1 + 1e-9) + 1e-12)))
        open_ = sum(int((~_circular_ipm(p - o.center_mass, -n, dirs, o.rho, mu, model,
                                        1e-8)[2]).sum()) for o, p, n in cases)
        ti, tr = statistics.median(times["ipm"]), statistics.median(times["column_generation"])
        ci, cr = statistics.median(cpu["ipm"]), statistics.median(cpu["column_generation"])
        print(f"{model}_circ: ipm {ti:.3f} ms per grasp x direction (runs "
              f"{', '.join(f'{t:.3f}' for t in times['ipm'])}; {ci:.3f} CPU ms), column "
              f"generation {tr:.3f} (runs "
              f"{', '.join(f'{t:.3f}' for t in times['column_generation'])}; {cr:.3f} CPU "
              f"ms): x{tr / ti:.1f} (CPU x{cr / ci:.1f}); max rel deviation {dev:.2e}, "
              f"brackets apart {apart}, capacity-0 directions {int(np.sum(lo_r == 0))} "
              f"(ipm {int(np.sum(lo_i == 0))}), left to the fallback {open_} of {len(lo_i)}")
    objs = {}
    for o, p, n in cases:
        objs.setdefault(o.name, (o, [], []))
        objs[o.name][1].append(p)
        objs[o.name][2].append(n)
    bt, bc, dev = [], [], 0.0
    for _ in range(args.runs):
        t0, c0 = time.perf_counter(), time.process_time()
        got = {name: circular_capacities(np.array(P), np.array(N), o.center_mass, o.rho, mu,
                                         dirs) for name, (o, P, N) in objs.items()}
        bt.append((time.perf_counter() - t0) * 1e3 / (2 * per))
        bc.append((time.process_time() - c0) * 1e3 / (2 * per))
    for name, (o, P, N) in objs.items():
        for g in range(len(P)):
            for model in ("l1", "linf"):
                ref = capacity_bracket(P[g], N[g], o.center_mass, o.rho, mu, dirs, model,
                                       "circular", method="column_generation")[0]
                dev = max(dev, float(np.max(np.abs(got[name][model][g] - ref)
                                            / np.maximum(ref, 1e-9))))
    print(f"circular_capacities (one call per object: grasps x 12 directions x l1, linf): "
          f"{statistics.median(bt):.3f} ms per grasp x direction x model (runs "
          f"{', '.join(f'{t:.3f}' for t in bt)}; {statistics.median(bc):.3f} CPU ms); max rel "
          f"deviation from column generation {dev:.2e}")
    if args.shake:
        shake_throughput([load_object(n) for n in args.objects.split(",")], args.shake,
                         args.runs)


def shake_throughput(objs, per_object: int, runs: int) -> None:
    """Step trials/s with the circular columns by the IPM / column generation / none."""
    from shake import _planned_fc

    import harness.analytic.capacity as capacity
    from harness.geometry.decomposition import decompose
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    from harness.sim.shake import shake_grasps

    ipm = capacity.direction_capacity

    def column_generation(points, normals, com, rho, mu, directions, model="l1",
                          cone="linear", cone_edges=8):
        return capacity.capacity_bracket(points, normals, com, rho, mu, directions, model,
                                         cone, cone_edges, method="column_generation")[0]

    decs = {o.name: decompose(o) for o in objs}  # not timed (cached once per object)
    sets = {o.name: _planned_fc(o, per_object) for o in objs}
    scene = SceneConfig()
    variants = {"circular by ipm": (ipm, ShakeConfig.of(control_trial=False)),
                "circular by column generation": (column_generation,
                                                  ShakeConfig.of(control_trial=False)),
                "no capacity columns": (ipm, ShakeConfig.of(control_trial=False,
                                                         capacities=()))}
    res = {k: [] for k in variants}
    try:
        for run in range(runs + 1):  # run 0 warms up (imports, first scene compiles): dropped
            for name, (fn, shake) in variants.items():
                capacity.direction_capacity = fn  # what shake._capacities imports per call
                wall = cpu = 0.0
                n = 0
                for o in objs:
                    t0, c0 = time.perf_counter(), time.process_time()
                    n += len(shake_grasps(o, sets[o.name], scene, shake, decs[o.name]))
                    wall += time.perf_counter() - t0
                    cpu += time.process_time() - c0
                if run:
                    res[name].append((n / wall, n / cpu))
    finally:
        capacity.direction_capacity = ipm
    print(f"shake throughput, step, default capacity columns ({', '.join(o.name for o in objs)},"
          f" {per_object} planned FC grasps each, same run, median of {runs}):")
    for name, r in res.items():
        print(f"  {name}: {statistics.median(a for a, _ in r):.1f} trials/s per core (runs "
              f"{', '.join(f'{a:.1f}' for a, _ in r)}; {statistics.median(b for _, b in r):.1f}"
              f" per CPU-second of this process)")

if __name__ == "__main__":
    main()
