"""`harness common-grasp`: one gripper configuration for a set of objects (Sintov et al.
2013, OCOG).

Plans each object's feasible grasps, joins them by frame-invariant feature vectors, finds
the configurations common to all objects (or the fewest that cover them), poses each on
every object, shakes it there, and writes common.csv, configs.csv, best.csv, common.md
and one PNG per configuration (docs/common_grasp.md). Each flag is a field of
harness.planners.common_grasp.CommonGraspConfig, with its name and its default.
"""

from __future__ import annotations

import dataclasses

HELP = ("find one grasp configuration common to a set of objects and validate it in "
        "simulation")
# (field, metavar, help): every scalar setting of the search, its default the field's.
FLAGS = (
    ("mu", "MU", "Coulomb friction of the planning, scoring and simulation"),
    ("q_min", "Q0", "least eps_l1 of a feasible grasp"),
    ("distance_tol", "REL", "relative tolerance on the six contact distances (0.05 = 5 %%)"),
    ("angle_tol_deg", "DEG", "tolerance on the normal-edge angles, deg (0 = atan(mu))"),
    ("max_configs", "K", "at most this many common configurations listed"),
    ("samples", "N", "surface samples per object"),
    ("grasps_per_object", "N", "planned grasps kept per object"),
    ("plan_time_s", "S", "planner budget per object, s"),
    ("iterations", "N", "deterministic planner budget: concurrent points per object (0 = "
                        "the --plan-time-s budget alone, not repeatable; with it "
                        "--plan-time-s is only a cap)"),
    ("max_members", "K", "cone members per concurrent point (more points, more diverse "
                         "sets; 0 = no cap)"),
    ("configs", "K", "configurations posed, shaken and drawn"),
    ("best_sample", "N", "each object's best grasp: the best of the matched ones and this "
                         "many more drawn uniformly"),
    ("seed", "SEED", "random seed"),
)


def register(sub) -> None:
    from harness.planners.common_grasp.config import CommonGraspConfig
    from harness.planners.strategies import CONCURRENT_STRATEGIES

    default = {f.name: f.default for f in dataclasses.fields(CommonGraspConfig)}
    p = sub.add_parser("common-grasp", help=HELP,
                       description="Common-grasp search (Sintov et al. 2013, OCOG) over the "
                                   "objects' feasible grasp sets (force closure, eps_l1 >= "
                                   "--q-min), validated by posing and shaking each "
                                   "configuration.")
    p.add_argument("--objects", nargs="+", required=True, metavar="NAME|PATH",
                   help="two or more built-ins, models or mesh files of one scale")
    p.add_argument("--scale", type=float, default=1.0, help="mesh scale to metres")
    p.add_argument("--strategy", default=default["strategy"], choices=CONCURRENT_STRATEGIES,
                   help=f"concurrent-point strategy of the planner (default "
                        f"{default['strategy']})")
    for name, metavar, text in FLAGS:
        p.add_argument("--" + name.replace("_", "-"), type=type(default[name]),
                       default=default[name], metavar=metavar,
                       help=f"{text} (default {default[name]})")
    p.add_argument("--no-shake", dest="shake", action="store_false",
                   help="skip the simulation")
    p.add_argument("--no-pictures", dest="pictures", action="store_false",
                   help="skip the PNGs")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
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
    config = CommonGraspConfig(objects=tuple(args.objects), strategy=args.strategy,
                               shake=args.shake, pictures=args.pictures,
                               **{name: getattr(args, name) for name, _, _ in FLAGS})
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
