"""The common-grasp search's outputs: its tables, common.md and one PNG per configuration.

:func:`write_common_grasp` writes a harness.experiment.common_grasp.CommonGraspOutcome
into a folder (``COMMON_FILES`` and ``config_K.png``); docs/common_grasp.md explains the
columns. The names keep the search's first ones (``common.csv`` ...): results folders and
the report read them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# Sintov et al. 2013 named their search OCOG ("object common grasp").
TITLE = "# Common grasp (Sintov et al. 2013, OCOG)"
COMMON_FILES = ("common.csv", "configs.csv", "best.csv", "common.md")


def write_common_grasp(outcome, out_dir: str | Path, pictures: bool = True) -> list[Path]:
    """Write common.csv, configs.csv, best.csv, common.md and (``pictures``) one PNG per
    posed configuration of ``outcome`` (a CommonGraspOutcome) -> the paths written."""
    from harness.core.io import write_atomic, write_csv_atomic
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / name for name in COMMON_FILES]
    write_csv_atomic(outcome.common, paths[0])
    write_csv_atomic(outcome.configs, paths[1])
    write_csv_atomic(outcome.best, paths[2])
    write_atomic(paths[3], summary_markdown(outcome))
    if pictures:
        for cid in sorted({key[0] for key in outcome.posed}):
            p = out / f"config_{cid + 1}.png"
            draw_configuration(outcome, cid, p)
            paths.append(p)
    return paths


def no_common_markdown(object_names, reason) -> str:
    """common.md of a search that found no configuration grasping two or more objects."""
    return (f"{TITLE}\n\nObjects: {', '.join(object_names)}.\n\n"
            f"**No common grasp**: {reason}.\n")


def summary_markdown(outcome) -> str:
    """common.md: what was found, and common vs best per-object (eps and hold)."""
    r, search = outcome.result, outcome.config
    st = r.stats
    lines = [TITLE, "",
             f"Objects: {', '.join(r.names)}. mu = {search.mu:g}, Q0 = {search.q_min:g}, "
             f"distances within +-{100 * search.distance_tol:g} %, normal-edge angles "
             f"within {math.degrees(search.angle_tol_rad):.1f} deg.", ""]
    lines += ["| object | grasps | scored | feasible (of scored) |", "|---|---|---|---|"]
    for n in r.names:
        lines.append(f"| {n} | {st.get('grasps_' + n, 0)} | {st.get('scored_' + n, 0)} | "
                     f"{st.get('feasible_' + n, 0)} |")
    n = len(r.names)
    if st.get("joins") == "common first":
        lines += ["", f"Joins: common first (each object's grasps joined with the others in "
                  f"turn; {st.get('pairs', 0)} pairs in the first joins); "
                  f"{st.get(f'anchors_level_{n}', 0)} anchors match grasps of all {n} "
                  f"objects, {st.get('configurations', 0)} of them feasible with feasible "
                  f"matches on two or more; **{len(r.common)} common to all** (listed up to "
                  f"max_configs = {search.max_configs}). The lower levels were not needed."]
    else:
        lines += ["", f"Join: {st.get('pairs', 0)} tolerance pairs; "
                  f"{st.get(f'anchors_level_{n}', 0)} anchors match grasps of all {n} "
                  f"objects; {st.get('configurations', 0)} configurations grasp two or more "
                  f"objects (levels scored: {st.get('levels_evaluated', '')}); "
                  f"**{len(r.common)} common to all** (listed up to max_configs = "
                  f"{search.max_configs})."]
    if not r.common:
        groups = "; ".join("{" + ", ".join(r.names[k] for k in sorted(c.covers)) + "}"
                           for c in r.cover)
        lines.append(f"No single configuration grasps every object; greedy cover: "
                     f"{len(r.cover)} configurations ({groups}).")
    t = outcome.timings
    lines += ["", "Time: " + ", ".join(f"{k} {v:.1f} s" for k, v in t.items()
                                       if k in ("plan_s", "search_s", "pose_s", "shake_s",
                                                "total_s")) + ".", ""]
    return "\n".join(lines + _configurations_table(outcome.common)
                     + _versus_best_table(outcome.common, outcome.best)) + "\n"


def _configurations_table(df) -> list[str]:
    """Each configuration on each object: eps matched and posed, fit, hold."""
    lines: list[str] = []
    if len(df):
        lines += ["## Configurations on each object", "",
                  "eps_matched: the object's matched feasible grasp; eps_posed: the "
                  "configuration posed by the best rigid fit and snapped to the surface; "
                  "held: disturbance trials held (standard protocol).", "",
                  "| config | object | eps matched | eps posed | fit residual (mm) | "
                  "normal dev (deg) | held |", "|---|---|---|---|---|---|---|"]
        for _, row in df.iterrows():
            if not row["covered"]:
                lines.append(f"| {row['config_id'] + 1} | {row['object']} | not covered | "
                             "| | | |")
                continue
            held = (f"{int(row['trials_held'])}/{int(row['trials'])}"
                    if not _isnan(row.get("trials")) else "not shaken")
            lines.append(f"| {row['config_id'] + 1} | {row['object']} | "
                         f"{row['eps_matched']:.3f} | {row['eps_posed']:.3f} | "
                         f"{1000 * row['fit_residual_m']:.2f} | "
                         f"{row['normal_dev_max_deg']:.1f} | {held} |")
    return lines


def _versus_best_table(df, b) -> list[str]:
    """Configuration 1 against each object's best grasp (eps and hold)."""
    lines: list[str] = []
    if len(b) and len(df):
        first = df[(df["config_id"] == 0) & df["covered"]]
        lines += ["", "## Common (configuration 1) vs best per-object grasp", "",
                  "| object | eps common (posed) | eps best | held common | held best |",
                  "|---|---|---|---|---|"]
        for _, row in b.iterrows():
            c = first[first["object"] == row["object"]]
            ec = f"{c['eps_posed'].iloc[0]:.3f}" if len(c) else "not covered"
            hc = (f"{int(c['trials_held'].iloc[0])}/{int(c['trials'].iloc[0])}"
                  if len(c) and not _isnan(c["trials"].iloc[0]) else "-")
            hb = (f"{int(row['trials_held'])}/{int(row['trials'])}"
                  if not _isnan(row.get("trials")) else "-")
            lines.append(f"| {row['object']} | {ec} | {row['eps']:.3f} | {hc} | {hb} |")
        lines += ["", "The best per-object grasp is the highest-eps grasp among those "
                  "scored (every grasp that took part in a match plus a uniform sample)."]
    return lines


def _isnan(x) -> bool:
    try:
        return x is None or math.isnan(float(x))
    except (TypeError, ValueError):
        return True


def draw_configuration(outcome, cid: int, path: Path) -> None:
    """One PNG: configuration ``cid`` posed on every object it covers (shaded surface,
    the four contacts, their normals)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from harness.core.io import write_with

    objs = outcome.objects
    fig = plt.figure(figsize=(4.0 * len(objs), 4.2))
    df = outcome.common
    for k, obj in enumerate(objs):
        ax = fig.add_subplot(1, len(objs), k + 1, projection="3d")
        mesh = obj.mesh
        if len(mesh.faces) > 1500:
            try:
                mesh = mesh.simplify_quadric_decimation(face_count=1500)
            except Exception:  # fast_simplification missing: draw the full mesh
                mesh = obj.mesh
        tri = np.asarray(mesh.triangles)
        light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
        shade = 0.35 + 0.6 * np.clip(np.asarray(mesh.face_normals) @ light, 0, 1)
        colors = np.clip(np.outer(shade, [0.8, 0.7, 0.55]), 0, 1)
        ax.add_collection3d(Poly3DCollection(tri, facecolors=colors, edgecolors="none",
                                             alpha=0.55))
        row = df[(df["config_id"] == cid) & (df["object"] == obj.name)]
        title = f"{obj.name}: not covered by config {cid + 1}"
        if (cid, k) in outcome.posed:
            p = outcome.posed[(cid, k)]
            ln = 0.25 * float(np.max(obj.extents))
            ax.scatter(*p.points.T, color="crimson", s=40, depthshade=False)
            ax.quiver(*p.points.T, *(-p.normals * ln).T, color="crimson")
            r = row.iloc[0]
            held = (f", held {int(r['trials_held'])}/{int(r['trials'])} trials"
                    if not _isnan(r.get("trials")) else "")
            title = (f"config {cid + 1} posed on {obj.name}\n"
                     f"eps_posed {r['eps_posed']:.3f} (matched {r['eps_matched']:.3f})"
                     f"{held}\nfit residual {1000 * r['fit_residual_m']:.1f} mm")
        ax.set_title(title, fontsize=8)
        lo, hi = obj.bounds
        c, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2 * 1.2
        for setlim, ci in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
            setlim(c[ci] - half, c[ci] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
    fig.suptitle(f"Common configuration {cid + 1}: contacts (red) and inward finger "
                 "directions on each object", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.92))  # room for the suptitle above the panel titles
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


