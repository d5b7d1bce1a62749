"""Frame invariance of the shake: the same object, parts and grasps in two frames.

1. **Translation**: the object (mesh, mass mesh, CoACD parts) and its planned grasps
   moved by SHIFT, shaken with the same protocol; printed: trials, how many statuses and
   held flags differ, and the largest difference of the measured columns.
2. **Scene frame vs object frame** (``--quickstart``): per object, one table as shaken
   now; run it on two commits to count how many trial outcomes the scene frame changed.

    python benchmarks/frame_invariance.py [--grasps 24] [--strategy near_cm] [--objects box]
    python benchmarks/frame_invariance.py --quickstart --grasps 12 --save before.csv
    python benchmarks/frame_invariance.py --quickstart --grasps 12 --compare before.csv
"""

from __future__ import annotations

import argparse
import time

import numpy as np

SHIFT = (1.5, -0.8, 0.6)
QUICKSTART = ("box", "cone", "l_shape", "cylinder")
MEASURED = ("translation_m", "rotation_deg", "max_slip_m", "max_tip_force_n",
            "settle_translation_m", "grip_force_min_n")


def planned(obj, count: int, strategy: str):
    """The first ``count`` grasps of a small deterministic planner run."""
    from harness.planners import PlanConfig, plan_grasps
    cfg = PlanConfig(strategy=strategy, samples=300, max_iterations=16, max_grasps=count,
                     enumerate_limit=2000, time_limit_s=600.0)
    ss = obj.surface_samples(cfg.samples, cfg.sample_method, 0)
    return plan_grasps(obj, ss, cfg, np.random.default_rng(0))


def moved_grasps(gs, rot, shift):
    from harness.core.grasps import GraspSet
    rot = np.asarray(rot, float)
    return GraspSet(gs.indices, gs.points @ rot.T + np.asarray(shift, float),
                    gs.normals @ rot.T, object=gs.object, grasp_ids=gs.grasp_ids)


def translation(name: str, count: int, strategy: str, mags, control: bool) -> None:
    from harness.geometry.decomposition import decompose
    from harness.geometry.loading import load_object
    from harness.sim.frame import moved_object
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    from harness.sim.shake import shake_grasps
    obj = load_object(name)
    dec = decompose(obj)
    gs = planned(obj, count, strategy)
    obj2, dec2 = moved_object(obj, dec, np.eye(3), SHIFT)
    gs2 = moved_grasps(gs, np.eye(3), SHIFT)
    shake = ShakeConfig.of(magnitudes=tuple(mags), control_trial=control)
    t0 = time.perf_counter()
    a = shake_grasps(obj, gs, SceneConfig(), shake, dec)
    b = shake_grasps(obj2, gs2, SceneConfig(), shake, dec2)
    wall = time.perf_counter() - t0
    diff = {c: float(np.nanmax(np.abs(a[c].to_numpy() - b[c].to_numpy()))) for c in MEASURED}
    print(f"{name} ({len(gs)} {strategy} grasps, magnitudes {mags}, control {control}), "
          f"shift {SHIFT} m: {len(a)} trials, statuses {a.status.value_counts().to_dict()}; "
          f"{int((a.status != b.status).sum())} statuses and {int((a.held != b.held).sum())} "
          f"held flags differ; max |diff| {diff}; {wall:.0f} s")


def quickstart(count: int, save: str | None, compare: str | None) -> None:
    import pandas as pd

    from harness.geometry.decomposition import decompose
    from harness.geometry.loading import load_object
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    from harness.sim.shake import shake_grasps
    tables = []
    for name in QUICKSTART:
        obj = load_object(name)
        gs = planned(obj, count, "uniform")
        df = shake_grasps(obj, gs, SceneConfig(), ShakeConfig(), decompose(obj))
        df.insert(0, "object", name)
        print(f"{name}: centre of mass {np.round(obj.center_mass, 6)} m from the origin, "
              f"{len(df)} trials")
        tables.append(df)
    df = pd.concat(tables, ignore_index=True)
    if save:
        df.to_csv(save, index=False)
    if compare:
        ref = pd.read_csv(compare)
        for name in QUICKSTART:
            a, b = ref[ref.object == name], df[df.object == name]
            print(f"{name}: {int((a.status.to_numpy() != b.status.to_numpy()).sum())} of "
                  f"{len(a)} statuses, {int((a.held.to_numpy() != b.held.to_numpy()).sum())} "
                  "held flags differ")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default="box")
    ap.add_argument("--grasps", type=int, default=24)
    ap.add_argument("--strategy", default="near_cm")
    ap.add_argument("--magnitudes", default="0.2,0.4")
    ap.add_argument("--no-control", action="store_true")
    ap.add_argument("--quickstart", action="store_true")
    ap.add_argument("--save")
    ap.add_argument("--compare")
    a = ap.parse_args()
    if a.quickstart:
        quickstart(a.grasps, a.save, a.compare)
        return
    mags = [float(x) for x in a.magnitudes.split(",")]
    for name in a.objects.split(","):
        translation(name, a.grasps, a.strategy, mags, not a.no_control)


if __name__ == "__main__":
    main()
