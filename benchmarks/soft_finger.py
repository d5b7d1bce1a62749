"""Point vs soft-finger contacts on the same grasps: simulated hold and analytic FC / eps.

Per object (the quickstart's box, cone, l_shape, cylinder and a few shipped models): plan
grasps with harness.planners (each of ``--strategies``, ``--grasps`` per strategy; the
non-FC control strategy ``random`` included by default, since that is where torsion can
make a grasp FC), then shake the SAME grasps twice with the same ShakeConfig (same seed,
default protocol: oracle controller, steps of 0.25 / 0.5 / 1 grip along the 12 axes):
once with ``contact_model = "point"`` (condim 3) and once ``"soft"`` (condim 4,
``torsion_m`` of the scene, default harness.analytic.soft_finger.DEFAULT_TORSION_M). Prints,
per object and pooled:

* settled: grasps disturbed at all (not decided before the disturbance), of all grasps;
* held in all, among the settled: grasps held in every disturbance trial;
  both with Wilson 95 % intervals (harness.core.stats.wilson_interval);
* the analytic side on the same grasps: FC and median eps_L1 with point contacts (mu,
  8-edge cones) and with soft contacts at the same torsion_m (ScoreConfig l1_soft).

    nice python benchmarks/soft_finger.py [--grasps 6] [--objects box,cone,...]
        [--strategies uniform,random] [--torsion-m 0.001]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

QUICKSTART = ("box", "cone", "l_shape", "cylinder")
MODELS = ("tomato_soup_can", "mustard_bottle", "sugar_box")


def planned(obj, strategy: str, count: int, seed: int, parts, clearance_m: float):
    """Up to ``count`` grasps of ``strategy`` on ``obj`` (a GraspSet, planner's order):
    on the mesh for the built-ins, on the collision surface (the CoACD parts, as
    experiments/models.toml) for the scanned models, whose meshes the parts miss by mm."""
    from harness.geometry.primitives import BUILTINS
    from harness.planners import PlanConfig, plan_grasps
    surface = "mesh" if obj.name in BUILTINS else "collision"
    cfg = PlanConfig(strategy=strategy, mu=0.5, max_grasps=count, max_iterations=4,
                     surface=surface)
    samples = cfg.surface_samples(obj, seed, decomposition=parts, clearance_m=clearance_m)
    return plan_grasps(obj, samples, cfg, np.random.default_rng(seed), seed=seed)


def outcome(trials, statuses: dict) -> tuple[int, int, int, int, int]:
    """(grasps, settled, held in all among settled, trials run, trials held) of one trial
    table; the grasp-level
    statuses of those not settled are counted into ``statuses``."""
    from harness.sim.shake import NOT_DISTURBED_STATUSES
    t = trials[~trials["control"].astype(bool)]
    per = t.groupby("grasp_id")
    settled = ~per["status"].apply(lambda s: s.isin(NOT_DISTURBED_STATUSES).all())
    for st in per["status"].first()[~settled]:
        statuses[st] = statuses.get(st, 0) + 1
    held = per["held"].all() & settled
    run = t[~t["status"].isin(NOT_DISTURBED_STATUSES)]
    return (int(len(settled)), int(settled.sum()), int(held.sum()), int(len(run)),
            int(run["held"].sum()))


def rate(k: int, n: int) -> str:
    from harness.core.stats import wilson_interval
    if n == 0:
        return "-"
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} = {k / n:.2f} [{lo:.2f}, {hi:.2f}]"


def main(argv=None) -> None:
    import dataclasses

    from harness.analytic.metrics import ScoreConfig, score_grasps
    from harness.geometry.decomposition import decompose
    from harness.geometry.loading import load_object
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig, with_contact_model
    from harness.sim.shake import shake_grasps

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default=",".join(QUICKSTART + MODELS))
    ap.add_argument("--strategies", default="uniform,random")
    ap.add_argument("--grasps", type=int, default=6, help="grasps per object and strategy")
    ap.add_argument("--torsion-m", type=float, default=None)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)

    base = SceneConfig() if a.torsion_m is None else SceneConfig(torsion_m=a.torsion_m)
    scenes = {m: with_contact_model(base, m) for m in ("point", "soft")}
    shake = ShakeConfig.of(seed=a.seed, capacities=())
    score = ScoreConfig(metrics=("l1", "l1_soft"), torsion_m=base.torsion_m)
    print(f"torsion_m = {base.torsion_m} m, mu = {base.mu}, grip {base.hand.grip_force_n} N, "
          f"controller {shake.grip.controller}, magnitudes {shake.disturbance.magnitudes}, "
          f"directions {shake.disturbance.directions}")
    rows, totals = [], {m: np.zeros(5, int) for m in scenes}
    statuses: dict[str, dict] = {m: {} for m in scenes}
    fc_tot = np.zeros(3, int)
    t_all = time.perf_counter()
    for name in a.objects.split(","):
        obj = load_object(name)
        parts = decompose(obj)
        gsets = [planned(obj, s, a.grasps, a.seed, parts, base.hand.fingertip_radius_m)
                 for s in a.strategies.split(",")]
        gsets = [g for g in gsets if len(g)]
        if not gsets:
            continue
        from harness.core.grasps import GraspSet
        gs = GraspSet(np.concatenate([g.indices for g in gsets]),
                      np.concatenate([g.points for g in gsets]),
                      np.concatenate([g.normals for g in gsets]), object=obj.name)
        sc = score_grasps(gs.points, gs.normals, obj.center_mass, obj.rho,
                          dataclasses.replace(score, mu=base.mu))
        fc = np.array([len(gs), sc.force_closure.sum(), sc.fc_soft.sum()])
        fc_tot += fc
        res, secs = {}, {}
        for m, scene in scenes.items():
            t = time.perf_counter()
            res[m] = outcome(shake_grasps(obj, gs, scene, shake, decomposition=parts),
                             statuses[m])
            secs[m] = time.perf_counter() - t
            totals[m] += res[m]
        rows.append((obj.name, res, fc, float(np.median(sc.eps_l1)),
                     float(np.median(sc.eps_l1_soft)), secs))
    print("\n| object | grasps | settled point | settled soft | held in all / settled, "
          "point | held in all / settled, soft | trials held, point | trials held, soft | "
          "FC point | FC soft | median ε_L1 point | median ε_L1 soft | shake s point / soft |")
    print("|---" * 13 + "|")
    for name, res, fc, e_p, e_s, secs in rows:
        p, s = res["point"], res["soft"]
        print(f"| {name} | {p[0]} | {rate(p[1], p[0])} | {rate(s[1], s[0])} | "
              f"{rate(p[2], p[1])} | {rate(s[2], s[1])} | {rate(p[4], p[3])} | "
              f"{rate(s[4], s[3])} | {fc[1]} | {fc[2]} | {e_p:.4f} | "
              f"{e_s:.4f} | {secs['point']:.1f} / {secs['soft']:.1f} |")
    p, s = totals["point"], totals["soft"]
    print(f"| **all** | {p[0]} | {rate(p[1], p[0])} | {rate(s[1], s[0])} | "
          f"{rate(p[2], p[1])} | {rate(s[2], s[1])} | {rate(p[4], p[3])} | "
          f"{rate(s[4], s[3])} | {fc_tot[1]} | {fc_tot[2]} | | | |")
    print("(trials held: of the trials that ran; their Wilson interval treats trials as "
          "independent, which they are not within a grasp: too narrow)")
    for m in scenes:
        print(f"not settled, {m}: {statuses[m] or 'none'}")
    print(f"total {time.perf_counter() - t_all:.1f} s")


if __name__ == "__main__":
    main()
