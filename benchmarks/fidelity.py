"""Fidelity of the simulation against the analytic capacity (docs/protocol.md).

For box, l_shape and cup: plan grasps with harness.planners (PlanConfig, strategy
``--strategy``), keep the force-closure ones with eps_L1 >= ``--min-eps``, shake each with
the ``ramp`` profile (one trial per direction gives its breaking magnitude) under every
finger model x grip controller, and print

* the settle table (grasp units never disturbed, by status);
* the fidelity ratio, simulated break / analytic capacity per direction (median, IQR,
  5-95 %, Spearman of break vs capacity), per finger x controller, pooled over the objects,
  for capacity_l1 / capacity_linf (linearised cones) and their circular-cone versions;
* which of capacity_l1 (the eps_L1 model) and capacity_linf (the eps_Linf model) predicts
  each finger model better (higher Spearman; spread = IQR / median of the ratio);
* the cost of harness.analytic.capacity.direction_capacity, ms per grasp x direction
  (median of ``--runs`` runs over the same grasps and the 12 axis directions).

Capacities are in grip units as harness.sim.shake writes them (capacity_l1 = 4 x the L1
capacity; capacity_linf = finger_force_limit_ratio x the Linf capacity).

    nice python benchmarks/fidelity.py [--grasps 3] [--objects box,l_shape,cup]
        [--controllers oracle,noisy,measured,equal] [--fingers compliant,force]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def planned_grasps(obj, count: int, strategy: str, min_eps: float, seed: int):
    """Up to ``count`` planned force-closure grasps with eps_L1 >= min_eps (GraspSet)."""
    from harness.analytic.metrics import epsilon_l1
    from harness.planners import PlanConfig, plan_grasps
    cfg = PlanConfig(strategy=strategy, mu=0.5, max_grasps=20 * count)
    samples = obj.surface_samples(cfg.samples, method=cfg.sample_method, seed=seed)
    gs = plan_grasps(obj, samples, cfg, np.random.default_rng(seed), seed=seed)
    if not len(gs):
        return gs
    eps = epsilon_l1(gs.points, gs.normals, obj.center_mass, obj.rho, 0.5)
    keep = np.flatnonzero(eps >= min_eps)[:count]
    return gs.subset(keep)


def capacity_cost(grasps_by_object, runs: int) -> dict[str, float]:
    """Median ms per grasp x direction of direction_capacity for each model x cone."""
    from harness.analytic.capacity import direction_capacity
    dirs = np.vstack([np.eye(6), -np.eye(6)])
    out = {}
    for model in ("l1", "linf"):
        for cone in ("linear", "circular"):
            times = []
            for _ in range(runs):
                n, t0 = 0, time.perf_counter()
                for obj, gs in grasps_by_object:
                    for g in range(len(gs)):
                        direction_capacity(gs.points[g], gs.normals[g], obj.center_mass,
                                           obj.rho, 0.5, dirs, model, cone)
                        n += len(dirs)
                times.append((time.perf_counter() - t0) / max(n, 1) * 1e3)
            out[f"{model}/{cone}"] = statistics.median(times)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default="box,l_shape,cup")
    ap.add_argument("--grasps", type=int, default=3, help="grasps per object")
    ap.add_argument("--strategy", default="uniform")
    ap.add_argument("--min-eps", type=float, default=0.02)
    ap.add_argument("--controllers", default="oracle,noisy,measured,equal")
    ap.add_argument("--fingers", default="compliant,force")
    ap.add_argument("--profile", default="ramp")
    ap.add_argument("--runs", type=int, default=3, help="runs of the capacity timing")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)

    import pandas as pd

    from harness.geometry.decomposition import decompose
    from harness.geometry.loading import load_object
    from harness.report.fidelity import (
        better_capacity,
        fidelity_table,
        hold_stats,
        settle_markdown,
        settle_table,
    )
    from harness.sim.hand import HandConfig
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    from harness.sim.shake import shake_grasps

    frames, planned = [], []
    t_start = time.perf_counter()
    for name in a.objects.split(","):
        obj = load_object(name)
        gs = planned_grasps(obj, a.grasps, a.strategy, a.min_eps, a.seed)
        print(f"{name}: {len(gs)} planned FC grasps with eps_L1 >= {a.min_eps} "
              f"({a.strategy})", flush=True)
        if not len(gs):
            continue
        planned.append((obj, gs))
        dec = decompose(obj)
        for finger in a.fingers.split(","):
            scene = SceneConfig(hand=HandConfig(finger=finger))
            for controller in a.controllers.split(","):
                shake = ShakeConfig.of(controller=controller, profile=a.profile,
                                    control_trial=False, seed=a.seed)
                t0 = time.perf_counter()
                df = shake_grasps(obj, gs, scene, shake, dec)
                df.insert(0, "object", name)
                df.insert(1, "strategy", a.strategy)
                frames.append(df)
                print(f"  {finger:9s} {controller:8s} {len(df):4d} trials "
                      f"{time.perf_counter() - t0:6.1f} s", flush=True)
    if not frames:
        print("no grasps: nothing to shake")
        return
    trials = pd.concat(frames, ignore_index=True)
    print(f"\nsimulation: {time.perf_counter() - t_start:.0f} s wall\n")

    pd.set_option("display.width", 160)
    pd.set_option("display.max_columns", 30)
    print(settle_markdown(settle_table(trials)))
    for cond in (False, True) if a.profile != "ramp" else ():
        # (A ramp grows until the grasp breaks: every ramp trial ends not held, so hold
        # rates say nothing there; the breaks are the measurement.)
        hs = hold_stats(None, trials, cond)
        label = "conditional on settling" if cond else "end to end"
        print(f"hold rate {label}:")
        print(hs.drop(columns=["conditional", "strategy"], errors="ignore")
              .to_string(index=False, float_format=lambda x: f"{x:.3f}"))
        print()
    pooled = fidelity_table(trials, groups=("finger", "controller"))
    print("fidelity, simulated break / capacity per direction (pooled over objects):")
    print(pooled.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    print("\nper object:")
    per_obj = fidelity_table(trials, groups=("object", "finger", "controller"))
    per_obj = per_obj[per_obj["capacity"].isin(["capacity_l1", "capacity_linf"])]
    print(per_obj.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    for pair in (("capacity_l1", "capacity_linf"), ("capacity_l1_circ", "capacity_linf_circ")):
        print(f"\nwhich predicts better, {pair[0]} vs {pair[1]} (per finger x controller):")
        print(better_capacity(trials, pair).to_string(index=False,
                                                      float_format=lambda x: f"{x:.3f}"))
        print(f"\n... per finger, pooled over controllers ({pair[0]} vs {pair[1]}):")
        print(better_capacity(trials, pair, by=("finger",)).to_string(
            index=False, float_format=lambda x: f"{x:.3f}"))
    print("\ndirection_capacity cost, ms per grasp x direction (median of "
          f"{a.runs} runs, {sum(len(g) for _, g in planned)} grasps x 12 axis directions):")
    for k, v in capacity_cost(planned, a.runs).items():
        print(f"  {k:14s} {v:7.3f} ms")


if __name__ == "__main__":
    main()
