"""Cost and agreement of the gravity multiple (harness.sim.gravity_multiple).

Grasps: the antipodal box pinch of tests/sim/test_gravity_multiple.py and N random force
closure box grasps (eps_L1 >= 0.02, surface samples of seed 0, draws of seed 1). Per grasp
x axis (six), at the default ShakeConfig (g_max 8 g, 7 halvings, steps rising at 0.5
grip/s) and, for the pinch, also at g_max 40 g / 5 halvings with rise rates 0.5 and 2
grip/s: MuJoCo steps and wall / CPU seconds of one g-bisection (the settle excluded), the
reported multiple against the analytic L1 circular capacity in g, and how many brackets
contain it (lo <= capacity <= hi, or held to g_max with capacity >= g_max).

    python benchmarks/gravity_multiple.py [--grasps 4]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from harness.analytic.metrics import ScoreConfig, score_grasps
from harness.geometry.loading import load_object
from harness.sim import gravity_multiple as gm
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import GRAVITY_MPS2, SceneConfig
from harness.sim.shake import settle_grasp

BOX_P = np.array([[0.05, 0.015, 0.01], [0.05, -0.015, -0.01],
                  [-0.05, 0.015, -0.01], [-0.05, -0.015, 0.01]])
BOX_N = np.array([[1.0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]])


def fc_grasps(obj, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The first ``count`` random FC grasps with eps_L1 >= 0.02."""
    ss = obj.surface_samples(400, seed=0)
    idx = np.random.default_rng(1).integers(0, len(ss), (300 * count, 4))
    sc = score_grasps(ss.points[idx], ss.normals[idx], obj.center_mass, obj.rho,
                      ScoreConfig(mu=0.5))
    rows = np.flatnonzero(sc.force_closure & (sc.eps_l1 >= 0.02))[:count]
    return [(ss.points[idx[r]], ss.normals[idx[r]]) for r in rows]


def run(obj, p, n, shake: ShakeConfig, scene: SceneConfig) -> list[dict]:
    """The six g-bisections of one grasp: steps, seconds, multiple and capacity per axis."""
    sim, rec = settle_grasp(obj, p, n, scene, shake)
    if rec["status"] != "settled":
        return []
    weight = obj.mass * GRAVITY_MPS2 / scene.hand.grip_force_n
    caps = gm.g_capacities(p, n, obj.center_mass, obj.rho, scene.mu, obj.mass,
                           scene.hand.grip_force_n, GRAVITY_MPS2)
    out = []
    for i, u in enumerate(gm.force_axes()):
        s0, t0, c0 = sim.steps, time.perf_counter(), time.process_time()
        lo, hi, _, _ = gm.bisect_g(sim, u, weight, shake)
        out.append({"steps": sim.steps - s0, "wall_s": time.perf_counter() - t0,
                    "cpu_s": time.process_time() - c0, "lo": lo, "hi": hi, "cap": caps[i],
                    "inside": (lo <= caps[i] <= hi) if np.isfinite(hi)
                    else caps[i] >= shake.g.g_max})
    return out


def report(name: str, rows: list[dict]) -> None:
    if not rows:
        print(f"{name}: nothing settled")
        return
    st = np.array([r["steps"] for r in rows])
    w = np.array([r["wall_s"] for r in rows])
    c = np.array([r["cpu_s"] for r in rows])
    ratio = np.array([r["lo"] / r["cap"] for r in rows if r["cap"] > 0 and np.isfinite(r["hi"])])
    print(f"{name}: {len(rows)} grasp x axis bisections: steps median {np.median(st):.0f} "
          f"(max {st.max()}), wall {np.median(w):.3f} s median ({w.sum():.2f} s total), CPU "
          f"{np.median(c):.3f} s median; capacity inside the bracket "
          f"{sum(r['inside'] for r in rows)}/{len(rows)}; held / capacity (broke below "
          f"g_max) median {np.median(ratio) if len(ratio) else float('nan'):.3f}, range "
          f"{ratio.min() if len(ratio) else float('nan'):.3f}-"
          f"{ratio.max() if len(ratio) else float('nan'):.3f}")
    for r in rows[:6]:
        print(f"    lo {r['lo']:.3f} hi {r['hi']:.3f} capacity {r['cap']:.3f} g, "
              f"{r['steps']} steps")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=4)
    a = ap.parse_args()
    box, scene = load_object("box"), SceneConfig()
    base = dict(directions="gravity", control_trial=False, capacities=(), g_multiples=True)
    default = ShakeConfig.of(**base)
    report("pinch, default (8 g, 7 halvings, 0.5 grip/s)", run(box, BOX_P, BOX_N, default,
                                                               scene))
    for rate in (0.5, 2.0):
        report(f"pinch, 40 g, 5 halvings, {rate} grip/s",
               run(box, BOX_P, BOX_N, ShakeConfig.of(**base, g_max=40.0, g_iters=5,
                                                  g_rise_rate=rate), scene))
    grasps = fc_grasps(box, a.grasps)
    rows = []
    for p, n in grasps:
        rows += run(box, p, n, default, scene)
    report(f"{a.grasps} random FC box grasps, default", rows)
    rows = []
    for p, n in grasps:
        rows += run(box, p, n, ShakeConfig.of(**base, g_max=64.0, g_iters=7), scene)
    report(f"{a.grasps} random FC box grasps, 64 g, 7 halvings, 0.5 grip/s", rows)


if __name__ == "__main__":
    main()
