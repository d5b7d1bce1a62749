"""`harness common-grasp`: one gripper configuration for a set of objects (Sintov et al.
2013, OCOG).

Plans each object's feasible grasps, joins them by frame-invariant feature vectors, finds
the configurations common to all objects (or the fewest that cover them), poses each on
every object, shakes it there, and writes common.csv, configs.csv, best.csv, common.md
and one PNG per configuration (docs/common_grasp.md). Each flag is a declared field of
harness.planners.common_grasp.CommonGraspConfig (harness.cli.flags), with its name,
help and default.
"""

from __future__ import annotations

HELP = ("find one grasp configuration common to a set of objects and validate it in "
        "simulation")
# flags of their own (the command line takes the objects after --objects; a per-object
# budget table and the sweep switch are [common_grasp] keys only)
_OWN = frozenset({"objects", "plan_times_s", "grasp_sweep"})


def _owners():
    from harness.planners.common_grasp.config import CommonGraspConfig
    return (("search", CommonGraspConfig),)


def register(sub) -> None:
    from harness.cli.flags import add_flags
    p = sub.add_parser("common-grasp", help=HELP,
                       description="Common-grasp search (Sintov et al. 2013, OCOG) over the "
                                   "objects' feasible grasp sets (force closure, eps_l1 >= "
                                   "--q-min), validated by posing and shaking each "
                                   "configuration.")
    p.add_argument("--objects", nargs="+", required=True, metavar="NAME|PATH",
                   help="two or more built-ins, models or mesh files of one scale")
    p.add_argument("--scale", type=float, default=1.0, help="mesh scale to metres")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    add_flags(p.add_argument_group("the search (the [common_grasp] keys of the same names; "
                                   "docs/common_grasp.md)"), _owners(), skip=_OWN)
    p.set_defaults(handler=run)


def run(args) -> int:
    import sys
    from pathlib import Path

    from harness.core.errors import OutputError
    from harness.experiment.common_grasp import run_common_grasp
    from harness.experiment.common_grasp_output import write_common_grasp
    from harness.geometry.loading import load_object
    from harness.planners.common_grasp import CommonGraspConfig

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} is a file; give a folder")
    from harness.cli.flags import given
    config = CommonGraspConfig(objects=tuple(args.objects),
                               **given(args, _owners(), skip=_OWN)["search"])
    objects = [load_object(name, scale=args.scale) for name in args.objects]
    say = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr))
    outcome = run_common_grasp(objects, config, progress=say)
    paths = write_common_grasp(outcome, out, pictures=config.pictures)
    r = outcome.result
    if r.common:
        best = r.common[0]
        print(f"{len(r.common)} common configuration(s) for {', '.join(r.names)}; best "
              f"min eps {best.min_eps:.3f}; {outcome.timings['total_s']:.1f} s; wrote "
              f"{len(paths)} files to {out}")
    else:
        print(f"no configuration grasps all of {', '.join(r.names)}; cover of "
              f"{len(r.cover)}; {outcome.timings['total_s']:.1f} s; wrote {len(paths)} "
              f"files to {out}")
    return 0
