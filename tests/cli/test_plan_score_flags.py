"""`harness plan` runs the sweep's planner stage and `harness score` its scoring stage:
every key a sweep's [planner] (PlanConfig's part) and [metrics] sections take has its flag,
named after the key (or the declaration's flag), and every flag is such a key, a key set
per task in a sweep, or the command's own (object, out, seed, ...). The flags are generated
from the declarations (harness.cli.flags), so a field added to PlanConfig or ScoreConfig
gets its flag, its --help line and its docs row (tests/planners/test_planners_doc.py,
tests/analytic/test_score_doc.py)."""

from __future__ import annotations

import dataclasses

import pytest

from harness.analytic.metrics import ScoreConfig
from harness.cli.app import build_parser
from harness.experiment.sections import PlannerSweep, section_fields
from harness.planners import PlanConfig

# Set per task in a sweep, flags here: the task's strategy (the [planner] strategies axis),
# its mu ([friction] mu, or mu_plan / mu_metric) and cone_edges ([friction] cone_edges, one
# linearisation for the planner and the metrics); the scoring seed (the task's scoring
# stream) and torsion_m (the scene's: l1_soft is told the simulated fingertip's).
PER_TASK = {"plan": {"strategy", "mu", "cone_edges"},
            "score": {"mu", "cone_edges", "seed", "torsion_m"}}
# The commands' own flags (no config field): what to plan / score and where to write it;
# --half-angle sets mu (in degrees) and --seed seeds the task (plan) or --random (score).
OWN = {"plan": {"object", "out", "scale", "seed", "half_angle", "help"},
       "score": {"object", "grasps", "random", "out", "scale", "seed", "samples", "help"}}


def _parser(command: str):
    return build_parser(command)._subparsers._group_actions[0].choices[command]


def _flag_fields(command: str) -> dict[str, str]:
    """{flag: the config field it sets} of a command, by each flag's destination
    (owner__field: --time-limit is PlanConfig.time_limit_s, --metric-seed ScoreConfig.seed)."""
    out = {}
    for action in _parser(command)._actions:
        if "__" not in action.dest:
            assert action.dest in OWN[command], f"{command}: {action.option_strings}"
            continue
        for flag in action.option_strings:
            out[flag] = action.dest.split("__")[1]
    return out


def test_every_planner_key_has_its_plan_flag_and_the_reverse():
    sweep_own = {f.name for f in dataclasses.fields(PlannerSweep)}  # the sweep's axis
    keys = {n for cls, names in section_fields("planner") if cls is not PlannerSweep
            for n in names} | PER_TASK["plan"]
    fields = set(_flag_fields("plan").values())
    assert keys - fields == set(), f"[planner] keys without a harness plan flag: {keys - fields}"
    assert fields - keys == set(), f"flags that are no [planner] key: {fields - keys}"
    assert fields == {f.name for f in dataclasses.fields(PlanConfig)}
    assert not fields & sweep_own  # strategies, iterations, keep_grasps: sweeps only


def test_every_metrics_key_has_its_score_flag_and_the_reverse():
    keys = {n for _, names in section_fields("metrics") for n in names} | PER_TASK["score"]
    fields = set(_flag_fields("score").values())
    assert keys - fields == set(), f"[metrics] keys without a harness score flag: {keys - fields}"
    assert fields - keys == set(), f"flags that are no [metrics] key: {fields - keys}"
    assert fields == {f.name for f in dataclasses.fields(ScoreConfig)}


def test_the_flag_names_are_the_old_ones():
    """Generated names are the keys' (a declaration's flag= where the old flag differs);
    --prefilter, --angle-margin, --span-margin and --test-batch are new."""
    plan = _flag_fields("plan")
    assert plan["--time-limit"] == "time_limit_s" and plan["--no-prefilter"] == "prefilter"
    for flag in ("--strategy", "--mu", "--max-grasps", "--grasp-selection",
                 "--max-iterations", "--samples", "--sample-method", "--surface",
                 "--cone-edges", "--max-members", "--grasps-per-point", "--enumerate-limit",
                 "--medial-retries", "--angle-margin", "--span-margin", "--test-batch"):
        assert plan[flag] == flag[2:].replace("-", "_")
    score = _flag_fields("score")
    assert score["--metric-seed"] == "seed" and score["--metrics"] == "metrics"


@pytest.mark.parametrize("command", ["plan", "score"])
def test_every_flag_help_names_its_key_and_default(command):
    section = {"plan": "planner", "score": "metrics"}[command]
    for action in _parser(command)._actions:
        if "__" in action.dest:
            key = action.dest.split("__")[1]
            assert f"[{section}] {key})" in action.help and "default " in action.help, \
                action.help


def test_the_plan_flags_reach_the_config_and_keep_the_cli_budget():
    from harness.cli.plan import plan_config
    from harness.planners import config as pc
    p = _parser("plan")
    cfg = plan_config(p.parse_args(["--object", "box", "--angle-margin", "0.02",
                                    "--span-margin", "0.01", "--test-batch", "8",
                                    "--no-prefilter", "--strategy", "random4sp"]))
    assert (cfg.angle_margin, cfg.span_margin, cfg.test_batch, cfg.prefilter) == \
        (0.02, 0.01, 8, False)
    assert cfg.max_iterations == pc.CLI_RANDOM_ITERATIONS  # the CLI's budget, not None
    assert cfg.time_limit_s == pc.CLI_TIME_LIMIT_S and cfg.max_grasps == pc.CLI_MAX_GRASPS
    cfg = plan_config(p.parse_args(["--object", "box", "--half-angle", "10"]))
    assert cfg.mu == pytest.approx(0.176, abs=5e-4)
    assert cfg.grasps_per_point == -(-pc.CLI_MAX_GRASPS // pc.CLI_MAX_ITERATIONS)
    cfg = plan_config(p.parse_args(["--object", "box", "--time-limit", "0.2",
                                    "--max-grasps", "0"]))
    assert (cfg.time_limit_s, cfg.max_iterations, cfg.max_grasps) == (0.2, None, None)
    with pytest.raises(SystemExit):  # --mu and --half-angle exclude each other
        p.parse_args(["--object", "box", "--mu", "0.5", "--half-angle", "10"])


def test_the_score_flags_reach_the_config():
    from harness.cli.score import score_config
    args = _parser("score").parse_args(["--object", "box", "--random", "5", "--out", "o",
                                        "--metrics", "robust", "--metric-seed", "3",
                                        "--sigma-mu", "0.05"])
    cfg = score_config(args)
    assert (cfg.seed, cfg.sigma_mu, cfg.metrics) == (3, 0.05, ("l1", "robust"))
    assert score_config(_parser("score").parse_args(
        ["--object", "box", "--random", "5", "--out", "o"])) == ScoreConfig()
