"""`harness reach`: can a hand execute each grasp of a table? Inverse kinematics and the
collision check per grasp, one status each (docs/hands.md)."""

from __future__ import annotations

HELP = ("reach grasps with a hand: finger assignment, inverse kinematics and collision check, "
        "one status per grasp (reachable, unreachable, joint_limit, link_collision, "
        "self_collision)")


def owners():
    """(owner, config class) of the generated flags: the reach search's settings."""
    from harness.sim.reach import ReachConfig
    return (("reach", ReachConfig),)


def register(sub) -> None:
    from harness.cli.flags import add_flags
    from harness.sim.hands import hand_names
    p = sub.add_parser("reach", help=HELP)
    p.add_argument("--object", required=True, help="built-in name or mesh path")
    p.add_argument("--grasps", required=True, help="grasp CSV (harness plan output)")
    p.add_argument("--out", required=True, help="reach CSV to write (one row per grasp)")
    p.add_argument("--hand", required=True,
                   help=f"the hand: {', '.join(hand_names())}, or the path of a TOML hand "
                        "spec (docs/hands.md)")
    p.add_argument("--scale", type=float, default=1.0, help="mesh scale to metres (1)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the random wrist starts (default 0; keyed by grasp_id)")
    p.add_argument("--limit", type=int, default=None, help="reach only the first N grasps")
    add_flags(p.add_argument_group("the search (tolerances and IK settings; reasons: "
                                   "docs/hands.md)"), owners())
    p.set_defaults(handler=run)


def run(args) -> int:
    import time

    import numpy as np

    from harness.cli.flags import given
    from harness.cli.shake import _load_grasps
    from harness.core.errors import ConfigError
    from harness.core.io import check_output_file, write_csv_atomic
    from harness.geometry.decomposition import CoacdParams, decompose
    from harness.geometry.loading import load_object
    from harness.sim.hands import get_hand
    from harness.sim.reach import STATUSES, ReachConfig, reach_grasps

    hand = get_hand(args.hand)
    config = ReachConfig(**given(args, owners())["reach"])
    if args.limit is not None and args.limit < 1:
        raise ConfigError(f"--limit must be >= 1, got {args.limit}")
    check_output_file(args.out)
    obj = load_object(args.object, scale=args.scale)
    parts = decompose(obj, CoacdParams())  # the sweep's default parameters (same parts)
    _, grasps, _ = _load_grasps(args.grasps, obj, args.limit)
    if args.limit is not None:
        grasps = grasps.subset(np.arange(min(args.limit, len(grasps))))
    t = time.perf_counter()
    table = reach_grasps(obj, grasps, hand, config, parts,
                         seed=0 if args.seed is None else args.seed)
    dt = time.perf_counter() - t
    write_csv_atomic(table, args.out)
    counts = table["reach"].value_counts()
    said = ", ".join(f"{s} {int(counts[s])}" for s in STATUSES if s in counts)
    median = float(np.median(table["ik_time_s"])) if len(table) else 0.0
    print(f"{len(table)} grasps of {obj.name} with hand {hand.name} in {dt:.1f} s "
          f"(median {median * 1e3:.0f} ms per grasp): {said or 'none'}; wrote {args.out}")
    return 0
