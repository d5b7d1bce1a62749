"""report.md and report.json: :func:`write_report` computes the numbers, draws the plots
and pictures, and writes the markdown sections."""

from __future__ import annotations

from pathlib import Path

from harness.core.errors import HarnessError
from harness.core.io import write_atomic, write_json_atomic
from harness.experiment.report.numbers import (
    METRIC_LABEL,
    POPULATIONS,
    _ci,
    _clean,
    _f,
    compute_numbers,
    load_tables,
    prepare_grasps,
)
from harness.experiment.report.pictures import headline_metric, plot_grasp_pictures
from harness.experiment.report.plots import (
    plot_breaking,
    plot_calibration_deciles,
    plot_eps_by_strategy,
    plot_hold_vs_eps,
    plot_roc,
)

COMMON_MD = Path("common") / "common.md"  # harness.experiment.common (the [common] section)
POPULATION_TEXT = {"end_to_end": "end to end (never-settled grasps count as not held)",
                   "settled": "conditional on settling (never-disturbed grasps left out)"}


def _resolved_config(out_dir: Path):
    """The sweep's resolved config.toml (a ConfigError names the file when it is broken)."""
    from harness.experiment.config import load_config
    path = out_dir / "config.toml"
    if not path.is_file():
        raise HarnessError(f"{out_dir}: no config.toml; is this the results folder of a "
                           "sweep (harness run)?")
    return load_config(path)


def report_config(out_dir: Path) -> dict:
    """What the report needs from config.toml: ``sources`` {object name in the tables:
    what load_object gets}, ``scale``, ``density``, ``grip_force_n`` and ``note``.

    A results folder outlives the code that wrote it: when its config.toml no longer
    validates (a key renamed since), these few values are read from the raw TOML and
    ``note`` says so, so that the tables can still be reported."""
    import tomllib

    from harness.core.errors import ConfigError
    try:
        cfg = _resolved_config(out_dir)
    except ConfigError as exc:
        from harness.experiment.config import _is_named_object, resolve_mesh_path
        from harness.sim.shake import ShakeConfig
        try:
            raw = tomllib.loads((out_dir / "config.toml").read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError):
            raise exc from None
        objs = raw.get("objects", {})
        names = [str(n) for n in objs.get("names", [])]
        return {"sources": {Path(n).stem: n if _is_named_object(n)
                            else str(resolve_mesh_path(n, out_dir)) for n in names},
                "scale": float(objs.get("scale", 1.0)),
                "density": float(objs.get("density", 500.0)),
                "grip_force_n": float(raw.get("simulation", {}).get(
                    "grip_force_n", ShakeConfig().grip_force_n)),
                "note": f"config.toml does not validate with this version of the harness "
                        f"({exc}); objects, scale, density and grip force were read from "
                        "the raw file"}
    return {"sources": {Path(n).stem: cfg.object_source(n) for n in cfg.objects.names},
            "scale": cfg.objects.scale, "density": cfg.objects.density,
            "grip_force_n": cfg.shake.grip_force_n, "note": ""}


def _object_file_name(name: str) -> str:
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)
    return f"grasps_{safe}.png"


def write_report(out_dir: str | Path) -> dict:
    """Compute the numbers, draw the plots and write report.md + report.json in out_dir.

    A folder with a common-grasp output (``common/common.md``, the [common] section) gets
    it in the report; one with only that output (no grasp sweep) a report of it alone."""
    out_dir = Path(out_dir)
    if not (out_dir / "grasps.csv").is_file() and (out_dir / COMMON_MD).is_file():
        return _write_common_only_report(out_dir)
    tables = load_tables(out_dir)
    cfg = report_config(out_dir)
    nums = compute_numbers(tables)
    nums["config_note"] = cfg["note"]
    sources, grip = cfg["sources"], cfg["grip_force_n"]
    g = prepare_grasps(tables["grasps"])
    trials = tables["trials"]
    plots: dict[str, str] = {}
    drawers = [("hold_vs_eps.png", lambda p: len(g) and plot_hold_vs_eps(g, p)),
               ("roc.png", lambda p: len(g) and plot_roc(g, p)),
               ("eps_by_strategy.png", lambda p: len(g) and plot_eps_by_strategy(g, p)),
               ("breaking_vs_eps.png", lambda p: len(g) and plot_breaking(g, trials, grip, p))]
    drawers.append(("calibration.png", lambda p: len(g) and plot_calibration_deciles(g, p)))
    if nums["fidelity"]:
        from harness.experiment.fidelity import plot_break_vs_capacity
        drawers.append(("fidelity.png", lambda p: plot_break_vs_capacity(trials, p)))
    for name, fn in drawers:
        if fn(out_dir / name):
            plots[name] = name
    pictures = plot_grasp_pictures(g, sources, lambda n: out_dir / _object_file_name(n),
                                   scale=cfg["scale"], density=cfg["density"])
    nums["pictures"] = pictures
    nums["picture_rank_metric"] = headline_metric(g) if len(g) else None
    nums["plots"] = sorted(plots) + sorted(pictures.values())
    nums["common"] = COMMON_MD.as_posix() if (out_dir / COMMON_MD).is_file() else None
    nums = _clean(nums)
    write_json_atomic(nums, out_dir / "report.json")
    write_atomic(out_dir / "report.md", _markdown(out_dir, nums, tables, g, plots))
    return nums


def _markdown(out_dir: Path, nums: dict, tables: dict, g, plots: dict) -> str:
    h = nums["hold"]
    e, s = h["end_to_end"], h["settled"]
    why = ", ".join(f"{k} {v}" for k, v in nums["never_disturbed_by_status"].items())
    L = [f"# Sweep report: {out_dir.name}", ""]
    L += [f"- tasks: {nums['tasks']} ({nums['tasks_failed']} failed"
          + (", see task_errors.csv)" if nums["tasks_failed"] else ")"),
          f"- grasps: {nums['grasps']} scored, {nums['grasps_shaken']} shaken, "
          f"{nums['grasps_settled']} settled; trials: {nums['trials']} "
          f"({nums['control_trials']} zero-disturbance controls, not hold trials)",
          f"- **never disturbed** (did not settle): {nums['grasps_never_disturbed']} of "
          f"{nums['grasps_shaken']} shaken grasps" + (f" ({why})" if why else "")
          + "; per object and strategy below (Settle outcome)",
          f"- force-closure ratio (analytic, 8-edge cones): {_f(nums['fc_ratio'])}",
          f"- hold rate, end to end: {_f(e['hold_rate'])} {_ci(e['hold_rate_ci'])} "
          f"({e['trials_held']} of {e['trials']} trials); conditional on settling: "
          f"{_f(s['hold_rate'])} {_ci(s['hold_rate_ci'])} ({s['trials_held']} of "
          f"{s['trials']})",
          f"- held in every disturbance: {e['held_all']} of {e['grasps']} shaken grasps "
          f"(end to end), {s['held_all']} of {s['grasps']} settled grasps", ""]
    if nums.get("config_note"):
        L += [f"Note: {nums['config_note']}.", ""]
    if nums["settle_source"] != "grasps.csv settled":
        L += [f"Note: {nums['settle_source']} (tables from before the settle outcome).", ""]

    L += ["## Which metric predicts the simulated hold best?", "",
          "Label: the grasp held in every disturbance it was shaken with. AUC from the "
          "Mann–Whitney rank statistic with a 95 % percentile bootstrap CI (1000 "
          "resamples of grasps); the difference between the two best is a paired "
          "bootstrap (same resamples for both), decided only where its CI excludes 0. "
          "Among force-closure grasps is the planners' question (their grasps are all FC); "
          "pooled includes the non-FC control grasps, which inflates every AUC.", "",
          "Predictors (grasps.csv columns): FC = force_closure and ε_L1 / ε_Linf = eps_l1 / "
          "eps_linf with 8-edge cones; FC (circular) = fc_exact and exact ε_L1 = "
          "eps_l1_exact with circular cones; robust ε_L1 = eps_robust (mean ε_L1 over "
          "perturbed copies) and P(FC) = p_fc (their FC fraction); GWS volume = volume. "
          "Those absent or all NaN in grasps.csv are not listed.", ""]
    for key, b in nums["best_predictor"].items():
        pop, scope = key.split("|")
        where = ("among FC grasps" if scope == "fc_only" else "pooled") + ", " + \
            POPULATION_TEXT[pop]
        L.append(f"- {where}: {_best_text(b)}")
    L.append("")
    if nums.get("ramp_only"):
        L += ["**Every disturbance of this sweep is a ramp** (disturbances.profile = "
              "\"ramp\"): it grows until the grasp breaks, so no trial is 'held' and the "
              "hold statistics below are 0 by construction. The outcome is the breaking "
              "magnitude: see *Which metric predicts the breaking magnitude best?*", ""]
    L += _predictor_tables(nums)
    for pop in POPULATIONS:
        c = nums["confusion"][pop]
        L += [f"Force closure vs held in every disturbance, {POPULATION_TEXT[pop]}:", "",
              "| | held in all | not |", "|---|---|---|",
              f"| force closure | {c['fc_held']} | {c['fc_not_held']} |",
              f"| not force closure | {c['not_fc_held']} | {c['not_fc_not_held']} |", ""]

    L += _break_section(nums)
    L += _settle_section(tables, g)
    L += _hold_group_section(nums)
    L += _strategy_section(nums)
    if nums["fidelity"]:
        from harness.experiment import fidelity
        tr = tables["trials"]
        both = all(c in tr for c in ("capacity_l1", "capacity_linf"))
        better = fidelity.better_capacity(tr) if both else None
        L += [fidelity.fidelity_markdown(fidelity.fidelity_table(tr), better), ""]
    L += ["## CoACD decomposition warnings", ""]
    if nums["decomposition_warnings"]:
        for obj, ws in nums["decomposition_warnings"].items():
            L += [f"- **{obj}**:"] + [f"  - {w}" for w in ws]
        L.append("")
    else:
        L += ["None recorded (timings.csv / task markers).", ""]
    L += ["## Plots", ""]
    titles = {"hold_vs_eps.png": "Hold rate vs ε_L1 (binned, 95 % CI)",
              "roc.png": "ROC curves", "calibration.png": "Calibration",
              "eps_by_strategy.png": "ε_L1 per strategy",
              "breaking_vs_eps.png": "Breaking magnitude vs ε · grip force",
              "fidelity.png": "Simulated break vs analytic capacity"}
    for name, title in titles.items():
        if name in plots:
            L += [f"### {title}", "", f"![{title}]({name})", ""]
    metric = METRIC_LABEL.get(nums.get("picture_rank_metric") or "eps_l1", "ε_L1")
    for obj, name in nums["pictures"].items():
        L += [f"### {obj}: best and worst grasp per strategy (by {metric})", "",
              f"![{obj}]({name})", ""]
    if "breaking_vs_eps.png" not in plots:
        L += ["(No breaking-magnitude plot: no trial has a break_magnitude; use "
              "disturbances.mode = \"bisect\" or profile = \"ramp\".)", ""]
    L += _common_section(out_dir)
    L += ["Every number above is in report.json. Files: grasps.csv, trials.csv, summary.csv "
          "(deterministic), timings.csv (wall-clock), task_errors.csv, config.toml "
          "(resolved), provenance.json.", ""]
    return "\n".join(L)


def _break_section(nums: dict) -> list[str]:
    rows = nums.get("break_predictors") or []
    if not rows:
        return []
    b = nums["bisect"]
    out = ["## Which metric predicts the breaking magnitude best?", "",
           f"Per grasp, its weakest-direction simulated breaking magnitude ({b['grasps']} "
           "grasps broke in some direction); ε is a minimum over directions too, so like is "
           "compared with like. Spearman ρ with a 95 % percentile bootstrap CI (1000 "
           "resamples of grasps); the difference between the two best is paired (same "
           "resamples), decided only where its CI excludes 0.", ""]
    for scope, bb in nums["best_break_predictor"].items():
        where = "among FC grasps" if scope == "fc_only" else "pooled"
        if "best" not in bb:
            out.append(f"- {where}: {bb.get('note', 'n/a')}")
            continue
        t = (f"- {where}: **{METRIC_LABEL.get(bb['best'], bb['best'])}** (`{bb['best']}`), "
             f"ρ {_f(bb['best_rho'])} {_ci(bb['best_ci'])}")
        if "runner_up" in bb:
            verdict = "ahead" if bb["decided"] else "not distinguishable: the CI covers 0"
            t += (f"; next {METRIC_LABEL.get(bb['runner_up'], bb['runner_up'])} ρ "
                  f"{_f(bb['runner_up_rho'])} {_ci(bb['runner_up_ci'])}; difference "
                  f"{_f(bb['difference'], '+.3f')} {_ci(bb['difference_ci'], '+.3f')} on "
                  f"{bb['paired_grasps']} grasps ({verdict})")
        out.append(t)
    out += ["", "| predictor | ρ pooled [95 % CI] | n | ρ FC only [95 % CI] | n |",
            "|---|---|---|---|---|"]
    by = {(r["scope"], r["predictor"]): r for r in rows}
    for p in dict.fromkeys(r["predictor"] for r in rows):
        a, c = by.get(("pooled", p)), by.get(("fc_only", p))
        out.append(f"| {METRIC_LABEL.get(p, p)} | {_f(a['spearman'])} {_ci(a['ci'])} | "
                   f"{a['n']} | {_f(c['spearman'])} {_ci(c['ci'])} | {c['n']} |")
    return out + [""]


def _best_text(b: dict) -> str:
    if "best" not in b:
        return b.get("note", "n/a")
    name = METRIC_LABEL.get(b["best"], b["best"])
    t = f"**{name}** (`{b['best']}`), AUC {_f(b['best_auc'])} {_ci(b['best_ci'])}"
    if "runner_up" not in b:
        return t + f" ({b.get('note', '')})"
    other = METRIC_LABEL.get(b["runner_up"], b["runner_up"])
    verdict = "ahead" if b["decided"] else "not distinguishable: the CI covers 0"
    return (t + f"; next {other} AUC {_f(b['runner_up_auc'])} {_ci(b['runner_up_ci'])}; "
            f"difference {_f(b['difference'], '+.3f')} {_ci(b['difference_ci'], '+.3f')} "
            f"on {b['paired_grasps']} grasps ({verdict})")


def _predictor_tables(nums: dict) -> list[str]:
    rows = nums["predictor_rows"]
    out = []
    for pop in POPULATIONS:
        pr = [r for r in rows if r["population"] == pop]
        scopes = list(dict.fromkeys(r["scope"] for r in pr))
        preds = list(dict.fromkeys(r["predictor"] for r in pr))
        if not pr:
            continue
        by = {(r["scope"], r["predictor"]): r for r in pr}
        head = []
        for sc in scopes:
            r0 = next(r for r in pr if r["scope"] == sc)
            n = max(by[(sc, p)]["n"] for p in preds)
            held = max(by[(sc, p)]["n_held"] for p in preds)
            name = {"pooled": "pooled", "fc_only": "FC only"}.get(sc, sc.split(":", 1)[-1])
            head.append(f"{name} (n {n}, {held} held)" if r0 else name)
        out += [f"AUC [95 % CI]; Spearman ρ vs the grasp's hold rate — "
                f"{POPULATION_TEXT[pop]}:", "",
                "| predictor | " + " | ".join(head) + " |",
                "|---" * (len(head) + 1) + "|"]
        notes = []
        for p in preds:
            cells = []
            for sc in scopes:
                r = by[(sc, p)]
                cell = f"{_f(r['auc'])} {_ci(r['ci'])}; ρ {_f(r['spearman'])}" \
                    if r["auc"] is not None else f"n/a; ρ {_f(r['spearman'])}"
                if r["note"]:
                    notes.append(f"{p}, {sc}: {r['note']}")
                    cell += f" ({len(notes)})"
                cells.append(cell)
            out.append(f"| {METRIC_LABEL.get(p, p)} | " + " | ".join(cells) + " |")
        out.append("")
        if notes:
            out += [f"({i}) {t}" for i, t in enumerate(notes, 1)] + [""]
    return out


def _settle_section(tables: dict, g) -> list[str]:
    from harness.experiment.fidelity import settle_markdown, settle_table
    tr = tables["trials"]
    if not len(tr) or "grasp_id" not in tr:
        return ["## Settle outcome", "", "No trials.", ""]
    text = settle_markdown(settle_table(tr, g))
    return [text, "Statuses (harness.sim.shake): settle_failed = the object drifted past "
            "the settle tolerance while squeezed; no_contact = a fingertip never touched; "
            "geometry_mismatch = a planned contact is off the collision geometry (CoACD "
            "parts); settle_unstable = the simulation went unstable while settling; "
            "jammed = a tip force far above the servo limit.", ""]


def _hold_group_section(nums: dict) -> list[str]:
    rows = nums["hold_by_group"]
    if not rows:
        return []
    groups = [c for c in ("object", "strategy", "controller", "finger", "profile")
              if c in rows[0]]
    key = {}
    for r in rows:
        key.setdefault(tuple(r[c] for c in groups), {})[r["conditional"]] = r
    out = ["## Hold per object and strategy", "",
           "End to end (every shaken grasp) and conditional on settling; hold rate = held "
           "trials / trials; held in all = grasps held in every disturbance.", "",
           "| " + " | ".join(groups) + " | grasps | hold rate e2e | held in all e2e | "
           "settled grasps | hold rate settled | held in all settled |",
           "|---" * (len(groups) + 6) + "|"]
    for k, both in key.items():
        a, b = both.get(False, {}), both.get(True, {})
        out.append("| " + " | ".join(str(v) for v in k) +
                   f" | {a.get('grasps', 0)} | {_f(a.get('hold_rate'))} | "
                   f"{a.get('held_all', 0)} | {b.get('grasps', 0)} | "
                   f"{_f(b.get('hold_rate'))} | {b.get('held_all', 0)} |")
    return out + [""]


def _strategy_section(nums: dict) -> list[str]:
    out = ["## Strategies compared", "",
           "found = grasps the planner returned (timings.csv); scored = the uniform random "
           "subset scored and shaken (planner.keep_grasps); FC ratio over the scored grasps; "
           "**FC/s = found × FC ratio / planning wall time** (timings.csv plan_s, summed "
           "over tasks; wall-clock, varies run to run); distinct contacts = distinct surface "
           "samples used by the scored grasps (at most 4 × scored). Hold rates with 95 % "
           "cluster-bootstrap CIs (resampling grasps).", "",
           "| strategy | tasks | found | scored | FC ratio | FC/s | distinct contacts | "
           "ε_L1 median [q25, q75] | settled | hold rate e2e | hold rate settled | "
           "held-all e2e | held-all settled |", "|---" * 13 + "|"]
    for r in nums["strategies"]:
        out.append(
            f"| {r['strategy']} | {r['tasks']} | {r['found']} | {r['grasps']} | "
            f"{_f(r['fc_ratio'])} | {_f(r['fc_per_s'], '.1f')} | {r['distinct_contacts']} | "
            f"{_f(r['eps_l1_median'], '.4f')} [{_f(r['eps_l1_q25'], '.4f')}, "
            f"{_f(r['eps_l1_q75'], '.4f')}] | {r['grasps_settled']}/{r['grasps_shaken']} | "
            f"{_f(r['hold_rate'])} {_ci(r['hold_rate_ci'])} | "
            f"{_f(r['hold_rate_settled'])} {_ci(r['hold_rate_settled_ci'])} | "
            f"{_f(r['held_all_ratio'])} | {_f(r['held_all_ratio_settled'])} |")
    return out + ["", "Per object × strategy × mu: summary.csv.", ""]


def _common_section(out_dir: Path) -> list[str]:
    """The common-grasp output (seed 001) included: common.md with its headings one level
    down, a link to it, and its configuration pictures."""
    path = out_dir / COMMON_MD
    if not path.is_file():
        return []
    body = path.read_text(encoding="utf-8").splitlines()
    if body and body[0].startswith("# "):
        body = body[1:]  # its title: the section heading below says it
    d = COMMON_MD.parent.as_posix()
    L = ["## Common grasp over the objects (seed 001)", "",
         f"From [{COMMON_MD.as_posix()}]({COMMON_MD.as_posix()}) (tables: {d}/common.csv, "
         f"{d}/configs.csv, {d}/best.csv; docs/common.md explains the columns)."]
    L += ["#" + ln if ln.startswith("#") else ln for ln in body] + [""]
    for png in sorted((out_dir / d).glob("config_*.png"),
                      key=lambda q: int("".join(filter(str.isdigit, q.stem)) or 0)):
        rel = f"{d}/{png.name}"
        L += [f"![{png.stem.replace('_', ' ')}]({rel})", ""]
    return L + [""]


def _write_common_only_report(out_dir: Path) -> dict:
    """report.md / report.json of a folder holding only a common-grasp output."""
    L = [f"# Report: {out_dir.name}", "",
         "This folder holds the common-grasp search only (a config with [common] and no "
         "grasp sweep: no [planner] section, or common.grasp_sweep = false).", ""]
    L += _common_section(out_dir)
    pngs = sorted(f"{COMMON_MD.parent.as_posix()}/{q.name}"
                  for q in (out_dir / COMMON_MD.parent).glob("config_*.png"))
    nums = {"grasps": 0, "trials": 0, "plots": pngs, "common": COMMON_MD.as_posix()}
    write_json_atomic(nums, out_dir / "report.json")
    write_atomic(out_dir / "report.md", "\n".join(L))
    return nums
