"""`harness shake`: simulate disturbance trials for a grasp table (docs/protocol.md)."""

from __future__ import annotations

HELP = ("shake grasps in MuJoCo: apply disturbance wrenches, write one trial row per grasp x "
        "disturbance")
# flag -> (config class name, field, help). Defaults are None and filled from the
# dataclasses (SceneConfig / HandConfig / ShakeConfig are the only holders of the
# defaults); --help prints them.
_FLAGS = (
    ("--density", "scene", "density", float, "object density in the sim, kg/m^3"),
    ("--mu", "scene", "mu", float, "sim friction coefficient"),
    ("--noslip-iterations", "scene", "noslip_iterations", int, "MuJoCo noslip iterations"),
    ("--grip-force", "hand", "grip_force_n", float, "mean normal force per fingertip, N"),
    ("--directions", "shake", "directions", str, "axes | random:K | gravity, joined by +"),
    ("--window", "shake", "window_s", float, "disturbance window, s"),
    ("--ramp-rate", "shake", "ramp_rate", float, "ramp profile: growth, grip units per s"),
    ("--step-rise-rate", "shake", "step_rise_rate", float,
     "step profile: rise at this many grip units per s before the window (inf: at once)"),
    ("--seed", "shake", "seed", int, "seed for random directions and the noisy controller; "
     "a CSV with seed and seed_key columns uses its task's shake stream instead"),
    ("--execution-noise-position", "shake", "execution_noise_position_m", float,
     "execution noise: sigma of each tip's landing point along the surface, m"),
    ("--execution-noise-approach", "shake", "execution_noise_approach_deg", float,
     "execution noise: sigma of each finger's approach tilt, deg"),
    ("--execution-noise-pose-m", "shake", "execution_noise_pose_m", float,
     "execution noise: sigma of the object's position relative to the hand, m"),
    ("--execution-noise-pose-deg", "shake", "execution_noise_pose_deg", float,
     "execution noise: sigma of the object's orientation relative to the hand, deg"),
    ("--executions", "shake", "executions", int, "executions per grasp (trials.csv column "
     "execution)"),
)
# flag -> (config class name, field, choices constant, help)
_CHOICES = (
    ("--controller", "shake", "controller", "CONTROLLERS", "grip controller"),
    ("--finger", "hand", "finger", "FINGERS", "finger model"),
    ("--profile", "shake", "profile", "PROFILES", "disturbance profile"),
    ("--mode", "shake", "mode", "MODES", "fixed magnitudes or bisection of the break"),
)


# Fields with a fixed set of values (the named constant of the field's module).
_FIELD_CHOICES = {"cone": "CONES", "integrator": "INTEGRATORS", "contact_model": "CONTACT_MODELS"}


def _owners():
    """(owner, config class) of the flags: the scene, its hand, the protocol."""
    from harness.sim.hand import HandConfig
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    return (("scene", SceneConfig), ("hand", HandConfig), ("shake", ShakeConfig))


def _named() -> set[str]:
    """Fields with a flag of their own above (their own name, help and type)."""
    return ({f for _, _, f, _, _ in _FLAGS} | {f for _, _, f, _, _ in _CHOICES}
            | {"magnitudes", "gravity", "hand"})


def field_flags() -> list[tuple[str, str, str, object]]:
    """(flag, owner, field, annotation) for every other field of the stage: every
    [simulation] / [disturbances] key of a sweep has its flag here, named after the key
    (tests/cli/test_shake_flags.py checks both ways)."""
    import dataclasses
    import typing
    out = []
    for owner, cls in _owners():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name not in _named():
                out.append((f"--{f.name.replace('_', '-')}", owner, f.name, hints[f.name]))
    return out


def _add_field_flag(p, flag: str, owner: str, field: str, hint, default) -> None:
    """One generated flag: its type from the field's annotation; a bool is --x / --no-x,
    a tuple takes its values after the flag (none: an empty tuple)."""
    import argparse
    import typing

    from harness.sim import protocol, scene
    section = "disturbances" if field in protocol.DISTURBANCE_FIELDS else "simulation"
    shown = " ".join(map(str, default)) if isinstance(default, tuple) else default
    kw: dict = {"dest": f"{owner}__{field}", "default": None,
                "help": f"[{section}] {field} (default {shown}; docs/protocol.md)"}
    args = typing.get_args(hint)
    if hint is bool:
        kw["action"] = argparse.BooleanOptionalAction
    elif typing.get_origin(hint) is tuple:
        kw["type"] = args[0]
        kw["nargs"] = 2 if len(args) == 2 and args[1] is not Ellipsis else "*"
    else:
        kw["type"] = hint if hint in (int, float, str) else float
        if field in _FIELD_CHOICES:
            kw["choices"] = tuple(getattr(scene, _FIELD_CHOICES[field]))
    if "type" in kw and "choices" not in kw:
        kw["metavar"] = {int: "N", str: "S"}.get(kw["type"], "F")
    p.add_argument(flag, **kw)


def _defaults() -> dict[str, dict]:
    """{owner: {field: default}} for the flags' owners."""
    from dataclasses import MISSING, fields
    return {owner: {f.name: f.default if f.default is not MISSING else None
                    for f in fields(cls)} for owner, cls in _owners()}


def register(sub) -> None:
    from harness.sim import controllers, hand, profiles, protocol
    defaults = _defaults()
    scene_d, shake_d = defaults["scene"], defaults["shake"]
    p = sub.add_parser("shake", help=HELP)
    p.add_argument("--object", required=True, help="built-in name or mesh path")
    p.add_argument("--grasps", required=True, help="grasp CSV (harness plan output)")
    p.add_argument("--out", required=True, help="trial CSV to write")
    p.add_argument("--scale", type=float, default=1.0, help="mesh scale to metres (1)")
    for flag, owner, field, typ, text in _FLAGS:
        d = defaults[owner][field]
        p.add_argument(flag, type=typ, default=None, help=f"{text} (default {d})")
    p.add_argument("--magnitudes", type=float, nargs="+", default=None,
                   help=f"disturbance magnitudes relative to the grip (default "
                        f"{' '.join(str(m) for m in shake_d['magnitudes'])})")
    mods = {"CONTROLLERS": controllers, "FINGERS": hand, "PROFILES": profiles,
            "MODES": protocol}
    for flag, owner, field, const, text in _CHOICES:
        p.add_argument(flag, default=None, choices=getattr(mods[const], const),
                       help=f"{text} (default {defaults[owner][field]})")
    p.add_argument("--gravity", action="store_true", default=None,
                   help=f"gravity on (-z) during settle and trials (default {scene_d['gravity']})")
    p.add_argument("--limit", type=int, default=None, help="shake only the first N grasps")
    every = p.add_argument_group("every other protocol setting (the sweep's [simulation] and "
                                 "[disturbances] keys of the same names)")
    for flag, owner, field, hint in field_flags():
        _add_field_flag(every, flag, owner, field, hint, defaults[owner][field])
    p.set_defaults(handler=run)


def configs_from_args(args):
    """(SceneConfig with its HandConfig, ShakeConfig) from the flags; unset flags keep the
    dataclass defaults."""
    from harness.sim.hand import HandConfig
    from harness.sim.protocol import ShakeConfig
    from harness.sim.scene import SceneConfig
    kw = {"scene": {}, "hand": {}, "shake": {}}
    for flag, owner, field, _, _ in _FLAGS:
        v = getattr(args, flag[2:].replace("-", "_"))
        if v is not None:
            kw[owner][field] = v
    for flag, owner, field, _, _ in _CHOICES:
        v = getattr(args, flag[2:])
        if v is not None:
            kw[owner][field] = v
    if args.magnitudes is not None:
        kw["shake"]["magnitudes"] = tuple(args.magnitudes)
    if args.gravity:
        kw["scene"]["gravity"] = True
    for _, owner, field, _ in field_flags():
        v = getattr(args, f"{owner}__{field}")
        if v is not None:
            kw[owner][field] = tuple(v) if isinstance(v, list) else v
    if "contact_model" in kw["scene"] and "condim" not in kw["scene"]:
        # as in a sweep: the contact model alone is a complete setting (its condim)
        from harness.sim.scene import condim_of
        kw["scene"]["condim"] = condim_of(kw["scene"]["contact_model"])
    scene, shake = SceneConfig(hand=HandConfig(**kw["hand"]), **kw["scene"]), \
        ShakeConfig(**kw["shake"])
    shake.check_scene(scene)  # before any grasp is read or simulated
    shake.check_executions()
    return scene, shake


def run(args) -> int:
    import dataclasses
    import time

    import numpy as np

    from harness.core.errors import ConfigError
    from harness.core.io import check_output_file, write_csv_atomic
    from harness.experiment import pipeline
    from harness.geometry.decomposition import CoacdParams, decompose
    from harness.geometry.loading import load_object

    scene, shake = configs_from_args(args)
    if args.limit is not None and args.limit < 1:
        raise ConfigError(f"--limit must be >= 1, got {args.limit}")
    check_output_file(args.out)
    obj = load_object(args.object, scale=args.scale, density=scene.density)
    _, grasps, streams = _load_grasps(args.grasps, obj, args.limit)
    if streams is not None and args.seed is None:
        # the shake stream of the task that planned these grasps (as in a sweep)
        shake = dataclasses.replace(shake, seed=pipeline.stream_seed(streams["shake"]))
    if args.limit is not None:
        # (GraspSet.subset takes row indices, not a slice)
        grasps = grasps.subset(np.arange(min(args.limit, len(grasps))))
    t = time.perf_counter()
    parts = decompose(obj, CoacdParams())  # the sweep's default parameters (same parts)
    trials = pipeline.shake_stage(obj, grasps, scene, shake, parts)
    dt = time.perf_counter() - t
    write_csv_atomic(trials, args.out)
    counts = trials["status"].value_counts().to_dict()
    print(f"{len(trials)} trials on {len(grasps)} grasps of {obj.name} in {dt:.1f} s; "
          f"held {int(trials['held'].sum())}; statuses {counts}; wrote {args.out}")
    _explain_never_settled(trials, obj)
    return 0


def _load_grasps(path: str, obj, limit: int | None):
    """pipeline.load_grasp_table of the file's first ``limit`` rows only.

    Reading and checking a whole large grasp file costs memory in proportion to its rows,
    which ``--limit`` does not need: the header and the first rows are copied to a
    temporary file, which is read and validated instead; an error names the user's file
    (rows are numbered the same).
    """
    import os
    import tempfile

    from harness.core.errors import HarnessError
    from harness.experiment import pipeline
    if limit is None or not os.path.isfile(path):
        return pipeline.load_grasp_table(path, obj)
    with tempfile.TemporaryDirectory(prefix="harness-shake-") as tmp:
        head = os.path.join(tmp, os.path.basename(path))
        try:
            with open(path, "rb") as src, open(head, "wb") as dst:
                for i, line in enumerate(src):
                    if i > limit:
                        break
                    dst.write(line)
        except OSError:  # unreadable: the full read says why, naming the file
            return pipeline.load_grasp_table(path, obj)
        try:
            return pipeline.load_grasp_table(head, obj)
        except HarnessError as exc:
            raise type(exc)(str(exc).replace(head, str(path))) from None


def _explain_never_settled(trials, obj) -> None:
    """One stderr line when grasps never settled: a table of nothing but grasp-level
    statuses (a mis-scaled mesh's geometry_mismatch, docs/protocol.md "Geometry
    agreement") says nothing about why on its own."""
    import sys

    import numpy as np
    if "settled" not in trials or trials["settled"].all():
        return
    per_grasp = trials.loc[~trials["settled"].astype(bool)].groupby("grasp_id")["status"].first()
    why = per_grasp.value_counts().to_dict()
    n_all = trials["grasp_id"].nunique()
    hint = ""
    if "geometry_mismatch" in why:
        # The sim's geometry tolerances are absolute (mm, deg; docs/protocol.md).
        size = float(np.max(obj.extents))
        hint = (f"; geometry_mismatch: the convex parts are off the planned contacts by more "
                f"than the sim's geometry tolerances (docs/protocol.md, 'Geometry agreement')"
                f" -- {obj.name!r} is {size:.3g} m across" +
                ("; check its scale" if size > 0.5 else "; planning with --surface collision "
                 "puts contacts on the parts"))
    print(f"harness shake: note: {len(per_grasp)} of {n_all} grasps never settled "
          f"({', '.join(f'{k} {v}' for k, v in why.items())}): they were not disturbed"
          f"{hint}", file=sys.stderr)
