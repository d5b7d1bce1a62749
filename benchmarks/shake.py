"""Shake benchmark: throughput per profile, ramp vs bisect, settle before / after.

Grasps: the planner's (``uniform``, a deterministic budget: PLAN below), force closure with
eps_L1 >= 0.02, G per object; CoACD parts computed beforehand (a sweep decomposes each
object once, from its disk cache). Single process. Printed, median of R runs:

1. **Throughput** per profile (step: magnitudes 0.25, 0.5, 1 x 12 axes, 1 s window; shake:
   the same amplitudes at 2 Hz; ramp: one trial per axis) on the built-ins: trials/s =
   trials / wall time of ``shake_grasps`` (scene build, grip LP and settle included; the
   analytic capacity columns left out, ``capacities=()``, except on the first line, the
   default columns: the circular-cone ones are analytic LPs, not simulation), also per
   CPU-second of this process (a loaded shared machine deflates the wall-clock figure, not
   this one). Step trials with the early exit (default) and with full windows, and the
   agreement of their held / status on the same trials. Trial overhead = wall time of the
   trial loop / bare ``mj_step`` of the same number of steps from the same settled states,
   no Python checks: with the row's wrench held constant (one ``mj_step(nstep)`` call per
   trial), and for ramp / shake also under the trial's own load schedule (a load that
   changes every few steps costs MuJoCo's solver more iterations). Targets: >= 200 step
   trials/s per core, overhead <= 1.5x.
2. **Breaking magnitudes**, 12 per grasp: wall time of the ramp (one trial per axis) vs
   bisection (1 + bisect_iters step trials per axis) on the same grasps, in the same run,
   both with instantaneous steps (the v1 step) and with steps rising at the ramp's rate
   (``step_rise_rate``, the loading the ramp agrees with). Target: ramp >= 5x faster.
3. **Settle rates** before (commit 557d192's code and protocol: limits 1 mm / 2 deg,
   noslip 0, impratio 10, run from ``git archive 557d192`` in a subprocess) and after
   (this code, defaults; gravity off and on) on box, cone, l_shape, cylinder, cup.

    python benchmarks/shake.py [--grasps-per-object 2] [--runs 3] [--objects box,cup]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SETTLE_OBJECTS = ("box", "cone", "l_shape", "cylinder", "cup")
BEFORE_COMMIT = "557d192"


def _plan_config():
    from harness.planners import PlanConfig
    return PlanConfig(strategy="uniform", samples=300, max_iterations=16, max_grasps=12,
                      enumerate_limit=2000, time_limit_s=600.0)


def _planned_fc(obj, count: int):
    """The first ``count`` planner grasps with eps_L1 >= 0.02 (deterministic)."""
    from harness.analytic.metrics import ScoreConfig, score_grasps
    from harness.core.grasps import GraspSet
    from harness.planners import plan_grasps
    cfg = _plan_config()
    ss = obj.surface_samples(cfg.samples, cfg.sample_method, 0)
    gs = plan_grasps(obj, ss, cfg, np.random.default_rng(0))
    sc = score_grasps(gs.points, gs.normals, obj.center_mass, obj.rho,
                      ScoreConfig(mu=0.5, metrics=("l1", "volume")))
    keep = np.flatnonzero(sc.force_closure & (sc.eps_l1 >= 0.02))[:count]
    return GraspSet(gs.indices[keep], gs.points[keep], gs.normals[keep], object=obj.name,
                    grasp_ids=gs.grasp_ids[keep])


def _settled_sims(obj, grasps, scene, shake, dec):
    from harness.sim.shake import settle_grasp
    out = {}
    for g in range(len(grasps)):
        gid = int(grasps.grasp_ids[g])
        sim, rec = settle_grasp(obj, grasps.points[g], grasps.normals[g], scene, shake, dec,
                                gid)
        if rec["status"] == "settled":
            out[gid] = sim
    return out


def _bare_trial_seconds(sims, trials, shake=None) -> tuple[float, int]:
    """Bare mj_step time of the trials' steps from the settled states, no Python checks.

    shake None: the row's wrench held constant, one mj_step(nstep) call per trial. Else
    the trial's own load schedule (ramp / shake: the value at each chunk's midpoint, every
    profile_update_steps steps, as the trial loop sets it): a load that changes every few
    steps costs MuJoCo's solver more iterations than a constant one (its warm start is
    worse), which is physics, not Python overhead.
    """
    import math

    import mujoco

    from harness.sim.disturbances import disturbance_directions, scaled_wrench
    total, steps = 0.0, 0
    for gid, sim in sims.items():
        rows = trials[(trials.grasp_id == gid) & (trials.sim_steps > 0)]
        w = rows[["fx", "fy", "fz", "tx", "ty", "tz"]].to_numpy()
        n = rows.sim_steps.to_numpy()
        schedule = shake is not None and shake.disturbance.profile != "step"
        if schedule:
            dirs, labels = disturbance_directions(shake, gid)
            unit = {lab: scaled_wrench(u, 1.0, sim.hand.grip_force_n, sim.rho)
                    for u, lab in zip(dirs, labels, strict=True)}
            dt, ch = sim.sc.timestep_s, shake.trial.profile_update_steps
        for k in range(len(rows)):
            mujoco.mj_setState(sim.m, sim.d, sim.state, sim.state_spec)
            sim.d.xfrc_applied[:] = 0
            sim.d.xfrc_applied[sim.body] = w[k]
            nk = int(n[k])
            t0 = time.perf_counter()
            if not schedule:
                mujoco.mj_step(sim.m, sim.d, nk)
            else:
                uw = unit[rows.direction.iloc[k]]
                amp = float(rows.magnitude.iloc[k])
                done = 0
                while done < nk:
                    kk = min(ch, nk - done)
                    tm = (done + 0.5 * kk) * dt
                    if shake.disturbance.profile == "ramp":
                        sim.d.xfrc_applied[sim.body] = shake.disturbance.ramp_rate * tm * uw
                    else:
                        sim.d.xfrc_applied[sim.body] = amp * math.sin(
                            2 * math.pi * shake.disturbance.shake_frequency_hz * tm) * uw
                    mujoco.mj_step(sim.m, sim.d, kk)
                    done += kk
            total += time.perf_counter() - t0
            steps += nk
    return total, steps


def _loop_seconds(sims, shake) -> float:
    """Wall time of our trial loop alone (restore, chunks, checks) for every trial."""
    from harness.sim.disturbances import disturbance_directions
    total = 0.0
    for gid, sim in sims.items():
        dirs, _ = disturbance_directions(shake, gid)
        mags = (0.0,) if shake.disturbance.profile == "ramp" else shake.disturbance.magnitudes
        t0 = time.perf_counter()
        for u in dirs:
            for mag in mags:
                sim.trial(u, mag, shake.disturbance.profile)
        total += time.perf_counter() - t0
    return total


def throughput(objs, sets, decs, runs: int) -> None:
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    from harness.sim.shake import shake_grasps
    scene = SceneConfig()
    print(f"\n== 1. throughput (scene: noslip {scene.noslip_iterations}, impratio "
          f"{scene.impratio}, dt {scene.timestep_s} s) ==")
    base = dict(control_trial=False, capacities=())
    configs = {
        "step, default capacity columns": ShakeConfig.of(control_trial=False),
        "step": ShakeConfig.of(**base),
        "step, early_exit off (full windows)": ShakeConfig.of(early_exit=False, **base),
        "ramp": ShakeConfig.of(profile="ramp", **base),
        "shake": ShakeConfig.of(profile="shake", **base)}
    tables: dict[str, list] = {}
    for name, shake in configs.items():
        res = []
        for _ in range(runs):
            wall = cpu = loop = bare = bare_s = 0.0
            n_trials = n_sim = steps = 0
            tabs = []
            for o in objs:
                t0, c0 = time.perf_counter(), time.process_time()
                df = shake_grasps(o, sets[o.name], scene, shake, decs[o.name])
                wall += time.perf_counter() - t0
                cpu += time.process_time() - c0
                tabs.append(df)
                n_trials += len(df)
                n_sim += int((df.sim_steps > 0).sum())
                sims = _settled_sims(o, sets[o.name], scene, shake, decs[o.name])
                loop += _loop_seconds(sims, shake)
                b, s = _bare_trial_seconds(sims, df)
                bare, steps = bare + b, steps + s
                bare_s += _bare_trial_seconds(sims, df, shake)[0]
            tables[name] = tabs
            res.append({"tps": n_trials / wall, "cpu_tps": n_trials / cpu,
                        "sim_tps": n_sim / wall,
                        "overhead": loop / bare, "overhead_s": loop / bare_s,
                        "us": 1e6 * bare / max(steps, 1), "steps": steps / max(n_sim, 1),
                        "trials": n_trials})
        med = {k: statistics.median(r[k] for r in res) for k in res[0]}
        runs_tps = ", ".join(f"{r['tps']:.1f}" for r in res)
        sched = ("" if shake.disturbance.profile == "step" else
                 f", {med['overhead_s']:.2f}x bare mj_step under the same load schedule")
        print(f"{name}: {med['tps']:.1f} trials/s per core (runs {runs_tps}; "
              f"{med['sim_tps']:.1f} simulated; {med['cpu_tps']:.1f} per CPU-second of "
              f"this process), trial-loop overhead {med['overhead']:.2f}x "
              f"bare mj_step with a constant wrench{sched} ({med['us']:.1f} us/step bare, "
              f"{med['steps']:.0f} steps per simulated trial, {med['trials']:.0f} trials "
              "per run)")
    full = tables["step, early_exit off (full windows)"]
    fast = tables["step"]
    agree = sum(int(((a.status == b.status) & (a.held == b.held)).sum())
                for a, b in zip(full, fast, strict=True))
    total = sum(len(a) for a in full)
    steps_full = sum(int(a.sim_steps.sum()) for a in full)
    steps_fast = sum(int(b.sim_steps.sum()) for b in fast)
    print(f"early exit vs full windows, same trials: held and status agree on {agree}/{total}; "
          f"steps {steps_full} -> {steps_fast} (x{steps_full / max(steps_fast, 1):.2f} fewer)")
    print("targets: >= 200 step trials/s per core, overhead <= 1.5x")


def breaking(objs, sets, decs, runs: int) -> None:
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    from harness.sim.shake import shake_grasps
    scene = SceneConfig()
    ramp = ShakeConfig.of(profile="ramp", control_trial=False)
    configs = {"ramp": ramp,
               "bisect (instant steps)": ShakeConfig.of(mode="bisect", control_trial=False),
               "bisect (steps rising at the ramp rate)": ShakeConfig.of(
                   mode="bisect", step_rise_rate=ramp.disturbance.ramp_rate, control_trial=False)}
    rd = ramp.disturbance
    print(f"\n== 2. 12 breaking magnitudes per grasp (ramp {rd.ramp_rate} grip/s up to "
          f"{rd.ramp_max}; bisect {rd.bisect_iters} halvings of [0, {rd.bisect_max}]) ==")
    times: dict[str, list[float]] = {k: [] for k in configs}
    steps: dict[str, int] = {}
    n_grasps = sum(len(sets[o.name]) for o in objs)
    for _ in range(runs):
        for name, cfg in configs.items():
            t0 = time.perf_counter()
            n = 0
            for o in objs:
                df = shake_grasps(o, sets[o.name], scene, cfg, decs[o.name])
                n += int(df.sim_steps.sum())
            times[name].append(time.perf_counter() - t0)
            steps[name] = n
    t_r = statistics.median(times["ramp"])
    for name in configs:
        t = statistics.median(times[name])
        print(f"{name:40s}: {t / n_grasps:.3f} s per grasp ({steps[name] / n_grasps:.0f} "
              f"steps), ramp speed-up x{t / t_r:.1f} (steps x{steps[name] / steps['ramp']:.1f})")
    print("target: ramp >= 5x faster than bisect")


_BEFORE_SCRIPT = r"""
import json, sys, numpy as np
from harness.objects import load_object
from harness.grasps import GraspSet
from harness.shake import shake_grasps, ShakeConfig
data = np.load(sys.argv[1])
out = {}
for name in sys.argv[2].split(","):
    obj = load_object(name)
    p, n = data[name + "_p"], data[name + "_n"]
    gs = GraspSet(np.full((len(p), 4), -1), p, n)
    df = shake_grasps(obj, gs, ShakeConfig.of(magnitudes=(0.25,)))
    first = df.groupby("grasp_id").first()
    ok = ~first.status.isin(["settle_failed", "no_contact"]) \
        & np.isfinite(first.settle_translation_m.to_numpy(float))
    out[name] = [int(ok.sum()), len(first), first.status.value_counts().to_dict()]
print(json.dumps(out))
"""


def settle_rates(count: int) -> None:
    from harness.geometry.decomposition import decompose
    from harness.geometry.loading import load_object
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    from harness.sim.shake import shake_grasps
    print(f"\n== 3. settle rates, {count} planned FC grasps (eps_L1 >= 0.02) per object ==")
    objs = [load_object(n) for n in SETTLE_OBJECTS]
    sets = {o.name: _planned_fc(o, count) for o in objs}
    with tempfile.TemporaryDirectory() as tmp:
        npz = Path(tmp) / "grasps.npz"
        np.savez(npz, **{f"{k}_p": v.points for k, v in sets.items()},
                 **{f"{k}_n": v.normals for k, v in sets.items()})
        old = Path(tmp) / "old"
        old.mkdir()
        arch = subprocess.run(["git", "-C", str(REPO), "archive", BEFORE_COMMIT, "harness"],
                              check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=arch, check=True)
        env = dict(os.environ, PYTHONPATH=str(old))
        r = subprocess.run([sys.executable, "-c", _BEFORE_SCRIPT, str(npz),
                            ",".join(SETTLE_OBJECTS)], env=env, cwd=tmp,
                           capture_output=True, text=True)
        before = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else None
        if before is None:
            print(f"before ({BEFORE_COMMIT}) could not run: {r.stderr.strip()[-300:]}")
    tot = {"before": [0, 0], "after, gravity off": [0, 0], "after, gravity on": [0, 0]}
    for o in objs:
        cells = []
        if before is not None:
            b = before[o.name]
            cells.append(f"before {b[0]}/{b[1]} {b[2]}")
            tot["before"][0] += b[0]
            tot["before"][1] += b[1]
        for grav in (False, True):
            df = shake_grasps(o, sets[o.name], SceneConfig(gravity=grav),
                              ShakeConfig.of(directions="gravity", window_s=0.05,
                                          control_trial=False), decompose(o))
            first = df.groupby("grasp_id").first()
            key = f"after, gravity {'on' if grav else 'off'}"
            cells.append(f"{key} {int(first.settled.sum())}/{len(first)} "
                         f"(max {1e3 * first.settle_translation_m.max():.2f} mm, "
                         f"{first.settle_rotation_deg.max():.2f} deg)")
            tot[key][0] += int(first.settled.sum())
            tot[key][1] += len(first)
        print(f"{o.name:9s}: " + "; ".join(cells))
    print("total: " + "; ".join(f"{k} {v[0]}/{v[1]} = {v[0] / max(v[1], 1):.1%}"
                                for k, v in tot.items() if v[1]))


def main() -> None:
    from harness.geometry.decomposition import decompose
    from harness.geometry.loading import load_object
    from harness.geometry.primitives import BUILTINS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps-per-object", type=int, default=2)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--objects", default=",".join(BUILTINS))
    ap.add_argument("--break-runs", type=int, default=1,
                    help="runs of part 2 (bisection of rising steps is slow)")
    ap.add_argument("--settle-grasps", type=int, default=8)
    ap.add_argument("--skip", default="", help="comma list of parts to skip: 1,2,3")
    args = ap.parse_args()
    skip = set(args.skip.split(",")) - {""}
    objs = [load_object(n) for n in args.objects.split(",")]
    decs = {o.name: decompose(o) for o in objs}          # not timed (cached once per object)
    sets = {o.name: _planned_fc(o, args.grasps_per_object) for o in objs}
    print(f"objects: {', '.join(f'{o.name} ({decs[o.name].n_parts} parts)' for o in objs)}; "
          f"{args.grasps_per_object} planned FC grasps each; median of {args.runs} runs")
    if "1" not in skip:
        throughput(objs, sets, decs, args.runs)
    if "2" not in skip:
        breaking(objs, sets, decs, args.break_runs)
    if "3" not in skip:
        settle_rates(args.settle_grasps)
    print("reference: DexGraspBench ~18 trials/s per worker (full hand)")


if __name__ == "__main__":
    main()
