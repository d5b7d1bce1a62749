"""The common grasp of a set of objects, end to end: plan, search, pose, shake.

1. **Feasible sets** (Sintov et al. 2013's FCGS): for each object the concurrent planner's
   grasps (force closure under the linearised cone by construction) with
   ``eps_l1 >= q_min`` (harness.analytic.metrics). Scoring every grasp of a 10^5 set
   costs minutes and the join seconds, so eps is computed lazily for the grasps that take
   part in a match (harness.planners.common_grasp.find_common_grasps): the common set is
   the same as scoring everything first, since a grasp that matches nothing can be in no
   common configuration.
2. **Search**: feature vectors, k-d-tree join, cover (harness.planners.common_grasp).
3. **Pose** (a physical check the paper did not make): each configuration is placed on
   each object it covers (harness.planners.common_grasp.pose_configuration).
4. **Shake** the posed grasps and each object's best grasp with the standard protocol
   (harness.sim.shake.shake_grasps); the tables say where it held.

:func:`run_common_grasp` is the entry point; the outputs are written by
harness.experiment.common_grasp_output, an experiment's ``[common_grasp]`` section is run
by harness.experiment.common_grasp_section.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from harness.core.errors import ConfigError
from harness.core.seeds import stable_key
from harness.planners.common_grasp import (
    CommonGraspConfig,
    CommonGraspResult,
    FeasibleSet,
    GripperConfiguration,
    NoCommonGraspError,
    PosedGrasp,
    find_common_grasps,
    pose_configuration,
)

CONTACT_COLUMNS = [f"{k}{i}_{a}" for k in "pn" for i in range(4) for a in "xyz"]
COMMON_COLUMNS = (["config_id", "kind", "object", "covered", "grasp_row", "candidates",
                   "eps_matched", "fit_residual_m", "snap_max_m", "normal_dev_max_deg",
                   "eps_posed", "fc_posed", "settled", "trials", "trials_held", "hold_rate",
                   "held_all"] + CONTACT_COLUMNS)
CONFIG_COLUMNS = (["config_id", "kind", "rank", "anchor_object", "anchor_row", "covers",
                   "n_covered", "min_eps"] + CONTACT_COLUMNS)
BEST_COLUMNS = (["object", "grasp_row", "eps", "settled", "trials", "trials_held", "hold_rate",
                 "held_all"] + CONTACT_COLUMNS)
# A hint names the settings a user can change: `harness common-grasp`'s flags ("cli") or
# the [common_grasp] keys ("config"); a hint naming --q-min inside `harness run` points
# to a flag that command does not have.
WORDINGS = ("cli", "config")


@dataclass(frozen=True, eq=False)
class CommonGraspOutcome:
    """Everything a common-grasp run writes.

    Attributes:
        result: the search's answer (configurations, cover, counters, eps).
        common: DataFrame (COMMON_COLUMNS), one row per configuration x object.
        configs: DataFrame (CONFIG_COLUMNS), each configuration in the gripper frame.
        best: DataFrame (BEST_COLUMNS), each object's best grasp and its hold.
        posed: (config_id, object index) -> PosedGrasp.
        objects: the ObjectModels, in the order of the sets.
        timings: stage -> seconds (plan_s, search_s, pose_s, shake_s, total_s, ...).
        config: the settings it ran with.
    """

    result: CommonGraspResult
    common: object
    configs: object
    best: object
    posed: dict
    objects: tuple
    timings: dict
    config: CommonGraspConfig


def hint_name(field: str, wording: str) -> str:
    """How ``wording`` names a CommonGraspConfig field: ``--distance-tol`` or
    ``common_grasp.distance_tol``."""
    if wording not in WORDINGS:
        raise ConfigError(f"wording {wording!r} unknown; allowed: {' | '.join(WORDINGS)}")
    return "--" + field.replace("_", "-") if wording == "cli" else f"common_grasp.{field}"


def epsilon_l1_of(obj, points, normals, mu: float, cone_edges: int) -> np.ndarray:
    """(G,) eps_l1 (0 when not force closure) of grasps on ``obj`` (its com and rho)."""
    from harness.analytic import metrics
    points = np.asarray(points, float).reshape(-1, 4, 3)
    normals = np.asarray(normals, float).reshape(-1, 4, 3)
    if len(points) == 0:
        return np.zeros(0)
    return np.asarray(metrics.epsilon_l1(points, normals, obj.center_mass, obj.rho, mu,
                                         cone_edges), float)


# ---------------------------------------------------------------------------------------
# the candidate sets
# ---------------------------------------------------------------------------------------
def _streams(seed: int, name: str) -> list[np.random.SeedSequence]:
    """(samples, plan, best-sample) streams of one object: depend only on seed and name.
    The key's "common|" prefix is part of every stream: changing it changes every table."""
    return np.random.SeedSequence(int(seed), spawn_key=stable_key(f"common|{name}")).spawn(3)


def feasible_sets(objects: Sequence, plan, config: CommonGraspConfig,
                  progress: Callable[[str], None] | None = None
                  ) -> tuple[list[FeasibleSet], list[dict], dict]:
    """Plan each object's candidate set -> (FeasibleSets with eps unknown, the planner's
    stats per object, times).

    plan: a harness.planners.PlanConfig (its max_grasps is set to grasps_per_object and
    grasp_selection to "spread", so the set covers every concurrent point of the budget;
    an object's plan_times_s entry replaces its time_limit_s). Each set keeps its grasps
    as sample indices (FeasibleSet.from_samples: 8 bytes a grasp instead of 192) when the
    GraspSet's contacts are its samples gathered by its indices, as the planners give
    them (checked; otherwise the coordinates are kept); the GraspSets are not kept.
    """
    from harness.planners import plan_grasps
    say = progress or (lambda s: None)
    plan = plan.replace(max_grasps=config.grasps_per_object, grasp_selection="spread")
    budgets = dict(config.plan_times_s)
    sets, stats, times = [], [], {}
    for obj in objects:
        s_samp, s_plan, _ = _streams(config.seed, obj.name)
        t0 = time.perf_counter()
        samples = plan.surface_samples(obj, seed=int(s_samp.generate_state(1)[0]))
        p_obj = plan.replace(time_limit_s=float(budgets[obj.name])) if obj.name in budgets \
            else plan
        gs = plan_grasps(obj, samples, p_obj, np.random.default_rng(s_plan))
        times[obj.name] = time.perf_counter() - t0
        say(f"plan {obj.name}: {len(gs)} grasps in {times[obj.name]:.1f} s "
            f"({gs.stats.get('stopped_by', '')})")
        sets.append(_compact_set(obj.name, gs, samples))
        stats.append(dict(gs.stats))
        del gs
    return sets, stats, times


def _compact_set(name: str, gs, samples) -> FeasibleSet:
    """``gs`` as a FeasibleSet of sample indices when its contacts are exactly the samples
    its indices name (the same float64 values, so nothing downstream changes), else of
    its coordinates."""
    sp = np.asarray(samples.points, float)
    sn = np.asarray(samples.normals, float)
    idx = np.asarray(gs.indices)
    if idx.size and idx.min() >= 0 and idx.max() < len(sp):
        c = FeasibleSet.from_samples(name, idx, sp, sn)
        if all(_same_blocks(dense, lazy) for dense, lazy in ((gs.points, c.points),
                                                             (gs.normals, c.normals))):
            return c
    return FeasibleSet(name, gs.points, gs.normals)


def _same_blocks(dense: np.ndarray, lazy, block: int = 1 << 16) -> bool:
    """dense == lazy bit for bit, compared block by block (no full gathered copy)."""
    if len(dense) != len(lazy):
        return False
    return all(np.asarray(lazy[lo:lo + block]).tobytes() == dense[lo:lo + block].tobytes()
               for lo in range(0, len(dense), block))


# ---------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------
def run_common_grasp(objects: Sequence, config: CommonGraspConfig, plan=None, scene=None,
                     shake=None, progress: Callable[[str], None] | None = None,
                     sets: Sequence[FeasibleSet] | None = None,
                     wording: str = "cli") -> CommonGraspOutcome:
    """Common grasps of ``objects`` (ObjectModels with distinct names), validated.

    config: every setting (its ``objects`` are not read: the models are given). plan: the
    PlanConfig of the candidate sets (None: ``config.plan_config()``; its mu must be the
    config's). scene, shake: SceneConfig / ShakeConfig of the validation (None: the
    defaults, mu from the config). sets: precomputed candidate sets (skip planning; used
    by tests). Raises NoCommonGraspError when no configuration grasps two or more of the
    objects; its hint names the settings as ``wording`` says (:func:`hint_name`).
    """
    import pandas as pd

    say = progress or (lambda s: None)
    hint_name("q_min", wording)  # an unknown wording fails before any work
    plan = config.plan_config() if plan is None else plan
    _check_inputs(objects, plan, config)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if sets is None:
        sets, _, plan_times = feasible_sets(objects, plan, config, progress)
        timings.update({f"plan_{k}_s": v for k, v in plan_times.items()})
    timings["plan_s"] = time.perf_counter() - t0
    cone_edges = int(plan.cone_edges)

    def score(k: int, rows: np.ndarray) -> np.ndarray:
        s = sets[k]
        return epsilon_l1_of(objects[k], s.points[rows], s.normals[rows], config.mu,
                             cone_edges)

    t1 = time.perf_counter()
    result = _search(sets, [o.name for o in objects], config, score, say, wording)
    timings["search_s"] = time.perf_counter() - t1
    eps = [np.array(e, float) for e in result.eps]
    best_rows = [_best_row(config, s, k, eps, score) for k, s in enumerate(sets)]
    posed, rows, cfg_rows = _pose_all(objects, sets, result, config, cone_edges)
    timings["pose_s"] = time.perf_counter() - t1 - timings["search_s"]
    best = [{"object": obj.name, "grasp_row": r,
             "eps": float(eps[k][r]) if r >= 0 else math.nan,
             **(_contact_cols(sets[k].points[r], sets[k].normals[r]) if r >= 0 else {})}
            for k, (obj, r) in enumerate(zip(objects, best_rows, strict=True))]
    if config.shake:
        t2 = time.perf_counter()
        _validate(objects, sets, posed, rows, best, scene, shake, config.mu, say)
        timings["shake_s"] = time.perf_counter() - t2
    timings["total_s"] = time.perf_counter() - t0
    return CommonGraspOutcome(result, pd.DataFrame(rows, columns=COMMON_COLUMNS),
                              pd.DataFrame(cfg_rows, columns=CONFIG_COLUMNS),
                              pd.DataFrame(best, columns=BEST_COLUMNS), posed,
                              tuple(objects), timings, config)


def _check_inputs(objects: Sequence, plan, config: CommonGraspConfig) -> None:
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise ConfigError(f"objects: names must be distinct, got {', '.join(names)}")
    if abs(float(plan.mu) - float(config.mu)) > 1e-12:
        raise ConfigError(f"mu = {config.mu} (search) differs from the planner's mu = "
                          f"{plan.mu}; give one mu")


def _search(sets: Sequence[FeasibleSet], names: list[str], config: CommonGraspConfig, score,
            say, wording: str) -> CommonGraspResult:
    """find_common_grasps, its 'no feasible grasp' and 'no common grasp' told in the
    caller's wording."""
    try:
        result = find_common_grasps(sets, config, score=score, progress=say)
    except NoCommonGraspError:  # no object has a feasible grasp
        raise NoCommonGraspError(
            f"no common grasp: no object has a feasible grasp (force closure with eps_l1 >= "
            f"q_min = {config.q_min:g}) among its {', '.join(str(len(s)) for s in sets)} "
            f"candidates ({', '.join(names)}); try a lower "
            f"{hint_name('q_min', wording)} or more "
            f"{hint_name('grasps_per_object', wording)}") from None
    check_common(result, config, wording)
    return result


def _best_row(config: CommonGraspConfig, s: FeasibleSet, k: int, eps: list[np.ndarray],
              score) -> int:
    """Object k's best grasp (-1: none scored): the best of the grasps already scored and
    a uniform sample of best_sample more (scored here, into ``eps``)."""
    _, _, s_best = _streams(config.seed, s.name)
    rng = np.random.default_rng(s_best)
    extra = rng.choice(len(s), size=min(config.best_sample, len(s)), replace=False)
    todo = extra[np.isnan(eps[k][extra])]
    if len(todo):
        eps[k][todo] = score(k, todo)
    known = np.flatnonzero(~np.isnan(eps[k]))
    return int(known[np.argmax(eps[k][known])]) if len(known) else -1


def _pose_all(objects: Sequence, sets: Sequence[FeasibleSet], result: CommonGraspResult,
              config: CommonGraspConfig, cone_edges: int
              ) -> tuple[dict[tuple[int, int], PosedGrasp], list[dict], list[dict]]:
    """The first ``configs`` configurations (common ones, else the cover's) posed on every
    object they cover -> (posed, COMMON_COLUMNS rows, CONFIG_COLUMNS rows)."""
    chosen = list(result.common[: config.configs]) if result.common else \
        list(result.cover[: config.configs])
    kind = "common" if result.common else "cover"
    names = [o.name for o in objects]
    posed: dict[tuple[int, int], PosedGrasp] = {}
    rows, cfg_rows = [], []
    for cid, c in enumerate(chosen):
        cfg_rows.append({"config_id": cid, "kind": kind, "rank": cid + 1,
                         "anchor_object": names[c.anchor[0]], "anchor_row": c.anchor[1],
                         "covers": ";".join(names[k] for k in sorted(c.covers)),
                         "n_covered": len(c.covers), "min_eps": c.min_eps,
                         **_contact_cols(c.points, c.normals)})
        for k, obj in enumerate(objects):
            row = {"config_id": cid, "kind": kind, "object": obj.name,
                   "covered": k in c.covers}
            if k in c.covers:
                posed[(cid, k)] = p = pose_configuration(
                    obj, c.points, c.normals, sets[k].points[c.matches[k]],
                    sets[k].normals[c.matches[k]], config)
                row.update(_posed_columns(obj, c, k, p, config.mu, cone_edges))
            rows.append(row)
    return posed, rows, cfg_rows


def _posed_columns(obj, c: GripperConfiguration, k: int, p: PosedGrasp, mu: float,
                   cone_edges: int) -> dict:
    """The COMMON_COLUMNS of configuration c posed on object k (before the shake)."""
    e_posed = float(epsilon_l1_of(obj, p.points[None], p.normals[None], mu, cone_edges)[0])
    return dict(grasp_row=c.matches[k], candidates=c.candidates.get(k, 0),
                eps_matched=c.eps[k], fit_residual_m=p.fit_residual_m,
                snap_max_m=p.snap_max_m, normal_dev_max_deg=p.normal_dev_max_deg,
                eps_posed=e_posed, fc_posed=e_posed > 0,
                **_contact_cols(p.matched_points, p.matched_normals))


def check_common(result: CommonGraspResult, config: CommonGraspConfig,
                 wording: str = "cli") -> None:
    """Raise NoCommonGraspError (one line) when no configuration grasps two or more of
    the objects; a partial cover (some configuration grasps several) is an answer."""
    if not result.common and all(len(c.covers) < 2 for c in result.cover):
        raise NoCommonGraspError(no_common_message(result, config, wording))


def no_common_message(result: CommonGraspResult, config: CommonGraspConfig,
                      wording: str = "cli") -> str:
    """One line: why there is no common grasp, and what to try (the settings named as
    ``wording`` says, :func:`hint_name`)."""
    q_min, grasps, tol_name = (hint_name(f, wording) for f in
                               ("q_min", "grasps_per_object", "distance_tol"))
    st = result.stats
    n = len(result.names)
    feas = ", ".join(f"{k}: {st.get('feasible_' + k, 0)}" for k in result.names)
    tol = (f"distance_tol = {config.distance_tol:g}, angle_tol = "
           f"{math.degrees(config.angle_tol_rad):.1f} deg")
    anchors = int(st.get(f"anchors_level_{n}", 0) or 0)
    if anchors:
        # The join found grasps alike on every object; feasibility (eps) decided against
        # them: the binding setting is q_min (or too few grasps), not the tolerance.
        return (f"no common grasp: {anchors} anchors match grasps of all {n} objects "
                f"({', '.join(result.names)}) within the tolerance ({tol}), but none is "
                f"feasible (eps_l1 >= q_min = {config.q_min:g}) together with its matches "
                f"on two or more objects (feasible grasps: {feas}); try a lower "
                f"{q_min}, more {grasps}, or a looser {tol_name}")
    return (f"no common grasp: no configuration grasps two or more of "
            f"{', '.join(result.names)} within the tolerance ({tol}; "
            f"{st.get('pairs', 0)} tolerance pairs in the join; feasible grasps with "
            f"eps_l1 >= {config.q_min:g}: {feas}); try a looser {tol_name}, a "
            f"lower {q_min}, more {grasps}, or objects of one scale")


def _contact_cols(points, normals) -> dict[str, float]:
    vals = np.concatenate([np.asarray(points, float).reshape(12),
                           np.asarray(normals, float).reshape(12)])
    return dict(zip(CONTACT_COLUMNS, vals.tolist(), strict=True))


# ---------------------------------------------------------------------------------------
# the shake
# ---------------------------------------------------------------------------------------
def _shake_set(obj, points: np.ndarray, normals: np.ndarray, scene, shake, mu: float):
    """Shake G grasps on obj with the standard protocol -> per grasp (settled, disturbance
    trials, trials held, held_all). The zero-disturbance control rows (if the protocol
    runs them) are not counted as disturbance trials."""
    from harness.core.grasps import GraspSet
    from harness.sim import shake as shake_mod
    from harness.sim.scene import SceneConfig
    gs = GraspSet(np.full((len(points), 4), -1), points, normals, object=obj.name,
                  strategy="common")
    scene_cfg = scene if scene is not None else SceneConfig(mu=mu)
    shake_cfg = shake if shake is not None else shake_mod.ShakeConfig()
    df = shake_mod.shake_grasps(obj, gs, scene=scene_cfg, shake=shake_cfg)
    if "control" in df.columns:
        df = df[~df["control"].astype(bool)]
    not_disturbed = set(getattr(shake_mod, "NOT_DISTURBED_STATUSES",
                                ("settle_failed", "no_contact")))
    out = []
    for g in range(len(points)):
        t = df[df["grasp_id"] == g]
        settled = bool(len(t)) and not t["status"].isin(not_disturbed).all()
        held = int(t["held"].sum())
        out.append((settled, len(t), held, bool(len(t)) and held == len(t)))
    return out


def _hold_columns(settled: bool, n: int, held: int, held_all: bool) -> dict:
    return dict(settled=settled, trials=n, trials_held=held,
                hold_rate=held / n if n else math.nan, held_all=held_all)


def _validate(objects, sets, posed, rows, best, scene, shake, mu, say) -> None:
    """Shake, per object, its posed configurations and its best grasp; the hold columns
    go into ``rows`` (COMMON_COLUMNS) and ``best`` (BEST_COLUMNS)."""
    for k, obj in enumerate(objects):
        keys = sorted(key for key in posed if key[1] == k)
        pts = [posed[key].points for key in keys]
        nrm = [posed[key].normals for key in keys]
        b = best[k]
        has_best = b["grasp_row"] >= 0
        if has_best:
            pts.append(sets[k].points[b["grasp_row"]])
            nrm.append(sets[k].normals[b["grasp_row"]])
        if not pts:
            continue
        say(f"shake {obj.name}: {len(pts)} grasps")
        res = _shake_set(obj, np.stack(pts), np.stack(nrm), scene, shake, mu)
        for key, hold in zip(keys, res, strict=False):
            for row in rows:
                if row["config_id"] == key[0] and row["object"] == obj.name:
                    row.update(_hold_columns(*hold))
        if has_best:
            b.update(_hold_columns(*res[-1]))
