"""The [common] experiment section: `harness run` runs the common-grasp search (seed 001).

experiments/common.toml (seed 001's reproduction) is run through `harness run` with tiny
budgets; the outputs, the report's inclusion of common.md, --resume (a finished output is
verified, not recomputed; a damaged one is recomputed) and a changed config (refused) are
checked. The search itself is tested in tests/test_common.py.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from harness.core.errors import ConfigError
from harness.experiment.config import config_from_dict, load_config, to_toml

ROOT = Path(__file__).resolve().parents[1]
COMMON_TOML = ROOT / "experiments" / "common.toml"
# Tiny budgets (deterministic: concurrent points, the time only a cap): the search,
# posing and shaking all run, in seconds.
TINY = {"grasps": 1000, "iterations": 40, "plan_time_s": 60.0, "samples": 250, "configs": 1,
        "best_sample": 20}  # iterations: the deterministic planner budget


def _tiny_config(tmp_path: Path, **common) -> Path:
    """experiments/common.toml with tiny budgets, resolved and written to tmp_path."""
    cfg = load_config(COMMON_TOML, overrides={"common": TINY | common})
    path = tmp_path / "common.toml"
    path.write_text(to_toml(cfg))
    return path


def test_common_toml_is_seed_001s_setup():
    cfg = load_config(COMMON_TOML)
    c = cfg.common
    assert cfg.common_objects == ("box", "cylinder", "capsule", "ellipsoid")
    assert cfg.friction.mu == (0.6,) and c.q_min == 0.1 and c.samples >= 800
    assert c.tolerance == 0.05 and not cfg.runs_sweep  # [common] only: no grasp sweep


def test_common_section_is_validated_like_the_others():
    base = {"objects": {"names": ["box", "cylinder"]}}

    def error(common, **more) -> str:
        with pytest.raises(ConfigError) as exc:
            config_from_dict(base | more | {"common": common})
        return str(exc.value)

    msg = error({"grasp": 10})
    assert msg.startswith("common.grasp: unknown key; did you mean 'grasps'?")
    assert "valid keys in [common]" in msg
    assert error({"strategy": "random4sp"}).startswith("common.strategy = 'random4sp'")
    assert error({"tolerance": 0.0}).startswith("common.tolerance = 0.0 is out of range")
    assert error({"shake": 1}).startswith("common.shake")
    assert error({"objects": ["box"]}).startswith("common.objects")
    assert "unknown object 'bx'" in error({"objects": ["box", "bx"]})
    assert error({"plan_times_s": {"sphere": 1.0}}).startswith("common.plan_times_s.sphere")
    assert error({}, friction={"mu": [0.5, 1.0]}).startswith("friction.mu")
    with pytest.raises(ConfigError, match="objects.names"):
        config_from_dict({"common": {}})  # the default [objects] is one object


def test_common_section_round_trips_and_leaves_other_configs_alone():
    raw = {"objects": {"names": ["box", "sphere"]}, "friction": {"mu": [0.6]},
           "common": {"grasps": 500, "plan_times_s": {"sphere": 2.0}}}
    cfg = config_from_dict(raw)
    assert not cfg.runs_sweep and cfg.common.grasp_sweep is False  # no [planner]
    again = config_from_dict(tomllib.loads(to_toml(cfg)))
    assert again.common == cfg.common and again.identity() == cfg.identity()
    assert cfg.common.plan_time_for("sphere") == 2.0
    assert cfg.common.plan_time_for("box") == cfg.common.plan_time_s
    changed = config_from_dict(raw | {"common": raw["common"] | {"q_min": 0.2}})
    assert changed.identity() != cfg.identity()
    # A config without [common] writes no [common] (its identity is what it was).
    quick = load_config(ROOT / "experiments" / "quickstart.toml")
    assert quick.common is None and quick.runs_sweep and "[common]" not in to_toml(quick)
    # With a [planner] section the grasp sweep runs too (unless told otherwise).
    both = {"objects": {"names": ["box", "sphere"]},
            "planner": {"strategies": ["uniform"], "max_iterations": 1}, "common": {}}
    assert config_from_dict(both).runs_sweep
    assert not config_from_dict(both | {"common": {"grasp_sweep": False}}).runs_sweep


@pytest.mark.slow
def test_harness_run_common_toml_outputs_and_resume(tmp_path, capsys):
    import pandas as pd

    from harness.cli.app import main
    from harness.experiment.results import file_digest
    path = _tiny_config(tmp_path)
    out = tmp_path / "results"
    assert main(["run", str(path), "--output", str(out), "--quiet"]) == 0
    first = capsys.readouterr().out
    assert "common:" in first
    cdir = out / "common"
    common = pd.read_csv(cdir / "common.csv")
    configs = pd.read_csv(cdir / "configs.csv")
    best = pd.read_csv(cdir / "best.csv")
    names = ["box", "cylinder", "capsule", "ellipsoid"]
    assert len(configs) == 1 and list(common["object"]) == names
    assert list(best["object"]) == names
    covered = common[common["covered"].astype(bool)]
    assert len(covered) >= 2  # a configuration grasps two or more objects
    assert (covered["eps_matched"] >= 0.1 - 1e-12).all()
    eps_posed = covered["eps_posed"].to_numpy(float)
    assert np.isfinite(eps_posed).all() and (eps_posed >= 0).all()
    # Shaken with the standard protocol: every covered object has trials, none NaN.
    assert (covered["trials"] > 0).all() and covered["hold_rate"].between(0, 1).all()
    assert (best["eps"] >= 0.1).all() and (best["trials"] > 0).all()
    assert (cdir / "config_1.png").stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "## Common grasp over the objects (seed 001)" in report
    assert "(common/common.md)" in report and "![config 1](common/config_1.png)" in report
    marker = json.loads((cdir / "common.json").read_text())
    assert marker["status"] == "ok" and marker["objects"] == names
    assert all(file_digest(cdir / k)["sha256"] == v["sha256"]
               for k, v in marker["files"].items())
    assert not math.isnan(marker["timings"]["total_s"])

    # --resume: the finished output is verified and kept, not recomputed.
    stamp = (cdir / "common.json").stat().st_mtime_ns
    assert main(["run", str(path), "--output", str(out), "--quiet", "--resume"]) == 0
    assert "verified the finished output" in capsys.readouterr().out
    assert (cdir / "common.json").stat().st_mtime_ns == stamp
    # A damaged output is not trusted: --resume computes it again (the reason it gives).
    from harness.experiment.common import finished_common_problem
    ident = load_config(path).identity()
    assert finished_common_problem(out, ident) == ""
    (cdir / "best.csv").write_text("object\nbox\n")
    assert finished_common_problem(out, ident).startswith("best.csv changed (1 rows")
    (cdir / "best.csv").unlink()
    assert finished_common_problem(out, ident) == "best.csv is missing"
    assert finished_common_problem(out, "another") == "its marker names another config"
    # A changed config is refused, with or without --resume; the folder is untouched.
    (tmp_path / "changed").mkdir()
    changed = _tiny_config(tmp_path / "changed", q_min=0.12)
    before = sorted(p.name for p in cdir.iterdir())
    assert main(["run", str(changed), "--output", str(out), "--quiet", "--resume"]) == 2
    assert "another config" in capsys.readouterr().err
    assert main(["run", str(changed), "--output", str(out), "--quiet"]) == 2
    assert "already holds" in capsys.readouterr().err
    assert sorted(p.name for p in cdir.iterdir()) == before


def test_no_common_grasp_in_a_sweep_names_the_config_keys(tmp_path, capsys):
    """Inside `harness run` the hint names the [common] keys, not `harness common`'s flags
    (q_min 0.9: no grasp of a box or a cylinder is that good, so none is feasible)."""
    from harness.cli.app import main
    path = _tiny_config(tmp_path, objects=["box", "cylinder"], q_min=0.9, grasps=200)
    out = tmp_path / "results"
    assert main(["run", str(path), "--output", str(out), "--quiet", "--no-report"]) == 0
    line = capsys.readouterr().out.strip()
    assert "no common grasp: no object has a feasible grasp" in line, line
    assert "q_min = 0.9" in line and "common.q_min" in line and "common.grasps" in line
    assert "--" not in line, line
    assert "**No common grasp**" in (out / "common" / "common.md").read_text()
