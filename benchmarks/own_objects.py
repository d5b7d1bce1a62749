"""Settle and hold rates of `harness evaluate`'s defaults on meshes a user brings.

Runs the evaluate sweep (harness.experiment.evaluate: every planner on the collision
surface, every metric, the 12-axis shake) on the meshes given, then prints per object and
strategy the settle rate of the force-closure grasps, the hold rate among settled grasps
(held in every disturbance) and the statuses of the grasps that never settled, with 95 %
Wilson intervals; and the pooled figures per strategy family (concurrent planners vs
Random4SP). Wall time of the whole command is printed too.

    python benchmarks/own_objects.py MESH [MESH ...] [--scale F] [--out DIR] [--workers N]
    python benchmarks/own_objects.py --from DIR      # figures of a finished folder only
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import pandas as pd

CONCURRENT = ("uniform", "near_cm", "medial_point")


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)


def _rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {k / n:.3f} [{lo:.3f}, {hi:.3f}]" if n else "n/a"


def figures(out: Path) -> None:
    g = pd.read_csv(out / "grasps.csv")
    tr = pd.read_csv(out / "trials.csv")
    g["settled"] = g["settled"].astype(str).str.lower() == "true"
    g["held_all"] = g["held_all"].astype(str).str.lower() == "true"
    g["force_closure"] = g["force_closure"].astype(str).str.lower() == "true"
    status = (tr[tr["disturbance_id"] == 0].set_index(["task_id", "grasp_id"])["status"]
              if "task_id" in tr else None)
    fc = g[g["force_closure"]]
    print("per object x strategy (force-closure grasps):")
    for (obj, strat), d in fc.groupby(["object", "strategy"], sort=False):
        s = d[d["settled"]]
        lost = ""
        if status is not None:
            un = d[~d["settled"]]
            if len(un):
                st = status.reindex(list(zip(un["task_id"], un["grasp_id"], strict=True)))
                lost = "; never settled: " + ", ".join(
                    f"{k} {v}" for k, v in st.value_counts().items())
        print(f"  {obj:>16} {strat:>12}: settle {_rate(len(s), len(d))}; held-all among "
              f"settled {_rate(int(s['held_all'].sum()), len(s))}{lost}")
    print("pooled over objects:")
    for label, sel in (("concurrent planners", fc["strategy"].isin(CONCURRENT)),
                       ("random4sp", fc["strategy"] == "random4sp")):
        d = fc[sel]
        s = d[d["settled"]]
        print(f"  {label:>20}: settle {_rate(len(s), len(d))}; held-all among settled "
              f"{_rate(int(s['held_all'].sum()), len(s))}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("meshes", nargs="*")
    ap.add_argument("--scale", type=float, default=None)
    ap.add_argument("--out", default="results/own_objects")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--from", dest="from_dir", default=None)
    a = ap.parse_args(argv)
    if a.from_dir:
        figures(Path(a.from_dir))
        return 0
    if not a.meshes:
        ap.error("give mesh files, or --from DIR")
    from harness.cli import main as harness
    cmd = ["evaluate", *a.meshes, "--out", a.out, "--overwrite"]
    if a.scale is not None:
        cmd += ["--scale", str(a.scale)]
    if a.workers:
        cmd += ["--workers", str(a.workers)]
    t0 = time.perf_counter()
    rc = harness(cmd)
    print(f"harness evaluate: exit {rc}, {time.perf_counter() - t0:.1f} s wall")
    figures(Path(a.out))
    return rc


if __name__ == "__main__":
    sys.exit(main())
