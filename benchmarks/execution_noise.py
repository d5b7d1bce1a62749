"""Execution noise benchmark: does robust ε / P(FC) predict the hold probability under
execution noise better than plain ε?

Objects: the quickstart's built-ins (experiments/quickstart.toml) and the shipped models
(experiments/models.toml), planned as those sweeps plan them (their [planner] and
[objects] sections, strategy ``random4sp`` for all: FC grasps of every quality), G grasps
per object (``keep_stage``). Each grasp is executed K times (harness.sim.execution) at two
noise levels; its hold probability (held / settled executions) and end-to-end hold
fraction are predicted by ε_L1, ε_Linf, exact ε_L1, GWS volume and the robust metrics
computed twice: with σ's **matched** to the execution noise (contact σ = sqrt(σ_pos² +
σ_pose_m² + (σ_pose_rad ρ)²): the landing error, the pose translation and the pose
rotation at the object's radius of gyration; normal σ = sqrt(σ_approach² + σ_pose_deg²);
μ and com exact, as in the simulation) and with the metric's **default** σ's (5 mm, 2°,
μ 0.1, com 2 mm: mismatched). Printed: the predictor table (Spearman ρ and AUC of "held
in at least half", 95 % bootstrap CIs over grasps) per noise level, and the wall time.

``--cost R``: instead, the cost of one execution. Per object, ``shake_grasps`` on the same
grasps once plain (σ 0, K = 1: the plain protocol) and once at each noise level with K
executions, alternated in the same process R times; printed, the median over R of the
wall and CPU seconds per grasp x execution and its ratio to the plain run's seconds per
grasp (an execution rebuilds, re-grips and re-settles the scene, so the ratio is ~1 plus
the landing projection, minus the trials a missed landing never runs).

    python benchmarks/execution_noise.py [--grasps 6] [--executions 6] [--objects box,mug]
    python benchmarks/execution_noise.py --cost 3 [--grasps 4] [--executions 4]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONFIGS = ("experiments/quickstart.toml", "experiments/models.toml")
STRATEGY = "random4sp"
# (name, σ_pos m, σ_approach deg, σ_pose m, σ_pose deg)
LEVELS = (("low", 0.001, 3.0, 0.0005, 1.0), ("high", 0.003, 8.0, 0.0015, 3.0))
# The baseline: the planned contacts executed exactly, once (K copies would be identical),
# so its hold probability is 0 or 1 (held in every disturbance or not).
NONE = ("none", 0.0, 0.0, 0.0, 0.0)
ROBUST_SAMPLES = 32


def _robust_scores(obj, gs, mu: float, sig: tuple[float, float, float, float], seed: int):
    """(eps_robust, p_fc) with the given (contact m, normal deg, mu, com m) σ's."""
    from harness.analytic.metrics import ScoreConfig, score_grasps
    cfg = ScoreConfig(mu=mu, metrics=("l1", "robust"), robust_samples=ROBUST_SAMPLES,
                      sigma_contact_m=sig[0], sigma_normal_deg=sig[1], sigma_mu=sig[2],
                      sigma_com_m=sig[3], seed=seed)
    sc = score_grasps(gs.points, gs.normals, obj.center_mass, obj.rho, cfg,
                      grasp_keys=gs.grasp_ids)
    return sc.eps_robust, sc.p_fc


def _matched(obj, level) -> tuple[float, float, float, float]:
    _, s_pos, s_app, s_pose_m, s_pose_deg = level
    contact = math.sqrt(s_pos ** 2 + s_pose_m ** 2 + (math.radians(s_pose_deg) * obj.rho) ** 2)
    return contact, math.hypot(s_app, s_pose_deg), 0.0, 0.0


def _plan(cfg, name: str, n_grasps: int):
    """(object, decomposition, grasps, plain scores) of one object as its sweep plans it."""
    from harness.analytic.metrics import ScoreConfig, score_grasps
    from harness.experiment import pipeline
    from harness.experiment.tasks import Task
    from harness.geometry.loading import load_object
    mu = cfg.friction.mu[0]
    task = Task(cfg.object_source(name), name, STRATEGY, mu)
    ss = dict(zip(pipeline.STREAMS, task.seed_sequence(cfg.sweep.seed).spawn(
        len(pipeline.STREAMS)), strict=True))
    plan_cfg = cfg.plan_config(STRATEGY, mu)
    scene = cfg.scene_config(mu)
    obj = load_object(cfg.object_source(name), scale=cfg.objects.scale,
                      density=cfg.objects.density)
    dec = pipeline.decompose_locked(obj, cfg.coacd)
    samples = pipeline.sample_stage(obj, plan_cfg, ss["sample"], dec,
                                    clearance_m=scene.hand.fingertip_radius_m)
    gs = pipeline.keep_stage(pipeline.plan_stage(obj, samples, plan_cfg, ss["plan"]),
                             n_grasps, ss["keep"])
    plain = score_grasps(gs.points, gs.normals, obj.center_mass, obj.rho,
                         ScoreConfig(mu=mu, metrics=("l1", "linf", "volume", "exact")),
                         grasp_keys=gs.grasp_ids)
    return obj, dec, gs, plain, scene


def _noisy(shake, level):
    """The shake config with one noise level's σ's (one execution at level "none")."""
    _, s_pos, s_app, s_pose_m, s_pose_deg = level
    if level[0] == NONE[0]:
        shake = shake.replace(executions=1)
    return shake.replace(execution_noise_position_m=s_pos,
                               execution_noise_approach_deg=s_app,
                               execution_noise_pose_m=s_pose_m,
                               execution_noise_pose_deg=s_pose_deg)


def _level_rows(obj, dec, gs, plain, scene, shake, level, mu: float):
    """grasps.csv-like rows of one object at one noise level (scores + execution outcomes)."""
    import pandas as pd

    from harness.experiment.execution_outcomes import add_execution_outcomes
    from harness.sim.shake import shake_grasps
    trials = shake_grasps(obj, gs, scene, _noisy(shake, level), decomposition=dec)
    if "execution" not in trials:            # level none: the plain protocol, one execution
        trials = trials.assign(execution=0)
    g = pd.DataFrame({"object": obj.name, "grasp_id": gs.grasp_ids,
                      "eps_l1": plain.eps_l1, "eps_linf": plain.eps_linf,
                      "eps_l1_exact": plain.eps_l1_exact, "volume": plain.volume})
    g["eps_robust"], g["p_fc"] = _robust_scores(obj, gs, mu, _matched(obj, level), 0)
    g["eps_robust_default"], g["p_fc_default"] = _robust_scores(
        obj, gs, mu, (0.005, 2.0, 0.1, 0.002), 0)
    return add_execution_outcomes(g, trials), trials


def _cost(cfg, name: str, args, shake) -> list[str]:
    """Lines of the --cost table for one object (median of args.cost alternated runs)."""
    import statistics

    from harness.sim.shake import shake_grasps
    obj, dec, gs, _, scene = _plan(cfg, name, args.grasps)
    plain_cfg = shake.replace(executions=1)
    runs: dict[str, list[tuple[float, float]]] = {"plain": []}
    runs.update({lv[0]: [] for lv in LEVELS})
    for _ in range(args.cost):
        for key in runs:
            sh = plain_cfg
            if key != "plain":
                sh = _noisy(shake, next(v for v in LEVELS if v[0] == key))
            w, c = time.perf_counter(), time.process_time()
            shake_grasps(obj, gs, scene, sh, decomposition=dec)
            n = len(gs) * sh.execution.executions
            runs[key].append(((time.perf_counter() - w) / n, (time.process_time() - c) / n))
    med = {k: (statistics.median(r[0] for r in v), statistics.median(r[1] for r in v))
           for k, v in runs.items()}
    return [f"| {name} | {len(gs)} | {key} | {med[key][0]:.2f} | {med[key][1]:.2f} | "
            f"{med[key][1] / med['plain'][1]:.2f} |" for key in runs]


METRICS = ("eps_l1", "eps_linf", "eps_l1_exact", "volume", "eps_robust", "p_fc",
           "eps_robust_default", "p_fc_default")
LABELS = {"eps_robust": "robust ε_L1 (matched σ)", "p_fc": "P(FC) (matched σ)",
          "eps_robust_default": "robust ε_L1 (default σ)", "p_fc_default": "P(FC) (default σ)"}


def main(argv=None) -> int:
    import pandas as pd

    from harness.experiment.config import load_config
    from harness.report import execution as rep
    from harness.report.tables import METRIC_LABEL
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grasps", type=int, default=6, help="grasps per object (6)")
    ap.add_argument("--executions", type=int, default=6, help="executions per grasp (6)")
    ap.add_argument("--objects", default="", help="comma-separated subset of the objects")
    ap.add_argument("--levels", default="low,high",
                    help="noise levels, of none (σ 0, one execution: the baseline), low, "
                         "high (low,high)")
    ap.add_argument("--cost", type=int, default=0,
                    help="R > 0: measure the cost per execution instead (median of R runs)")
    args = ap.parse_args(argv)
    known = {lv[0]: lv for lv in (NONE, *LEVELS)}
    bad = [n for n in args.levels.split(",") if n not in known]
    if bad:
        ap.error(f"--levels: unknown {', '.join(bad)}; known: {', '.join(known)}")
    levels = [known[n] for n in args.levels.split(",")]
    METRIC_LABEL.update(LABELS)       # (this process only: the benchmark's own columns)
    only = {o for o in args.objects.split(",") if o}
    t0 = time.perf_counter()
    per_level: dict[str, list] = {lv[0]: [] for lv in levels}
    if args.cost:
        print("| object | grasps | run | wall s / execution | CPU s / execution "
              "| CPU ratio to plain |\n|---|---|---|---|---|---|")
    for path in CONFIGS:
        cfg = load_config(REPO / path)
        shake = cfg.shake_config(0).replace(executions=args.executions,
                                    capacities=())
        mu = cfg.friction.mu[0]
        for name in cfg.objects.names:
            if only and name not in only:
                continue
            if args.cost:
                print("\n".join(_cost(cfg, name, args, shake)), flush=True)
                continue
            t = time.perf_counter()
            obj, dec, gs, plain, scene = _plan(cfg, name, args.grasps)
            line = [f"{name}: {len(gs)} grasps"]
            for lv in levels:
                g, trials = _level_rows(obj, dec, gs, plain, scene, shake, lv, mu)
                per_level[lv[0]].append(g)
                line.append(f"{lv[0]}: settle {g.settle_probability.mean():.2f}, "
                            f"hold {g.hold_probability.mean():.2f}")
            print("; ".join(line) + f" ({time.perf_counter() - t:.0f} s)", flush=True)
    if args.cost:
        print(f"wall time {time.perf_counter() - t0:.0f} s")
        return 0
    for lv in levels:
        g = pd.concat(per_level[lv[0]], ignore_index=True)
        print(f"\n### {lv[0]}: σ_pos {lv[1] * 1e3:g} mm, σ_approach {lv[2]:g}°, pose "
              f"{lv[3] * 1e3:g} mm / {lv[4]:g}°; {len(g)} grasps x "
              f"{1 if lv is NONE else args.executions} "
              f"executions; mean settle probability {g.settle_probability.mean():.3f}, "
              f"mean hold probability {g.hold_probability.mean():.3f}\n")
        rows = rep.execution_predictor_rows(g, METRICS, tag=f"bench|{lv[0]}")
        print("\n".join(rep.execution_table(rows)))
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
