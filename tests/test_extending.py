"""docs/extending.md's worked examples run as written: the disturbance profile it adds
registers, is accepted where the built-in profiles are (ShakeConfig, the CLI's choices),
and drives real trials."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from harness.core.grasps import GraspSet
from harness.geometry.loading import load_object
from harness.sim import profiles
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig
from harness.sim.shake import settle_grasp, shake_grasps

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"
# the antipodal FC pinch of the box (tests/sim/test_gravity_multiple.py)
BOX_P = np.array([[0.05, 0.015, 0.01], [0.05, -0.015, -0.01],
                  [-0.05, 0.015, -0.01], [-0.05, -0.015, 0.01]])
BOX_N = np.array([[1.0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]])


def _section(title: str) -> str:
    text = DOC.read_text()
    return text.split(f"## {title}", 1)[1].split("\n## ", 1)[0]


def _blocks(section: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


@pytest.fixture
def triangle():
    """The profile of docs/extending.md, registered by running the page's code, and
    removed from the registry afterwards."""
    env: dict = {}
    for block in _blocks(_section("Adding a disturbance profile")):
        exec(compile(block, str(DOC), "exec"), env)
    yield profiles.PROFILES["triangle"]
    del profiles.PROFILES["triangle"]


def test_the_documented_profile_runs_where_the_built_ins_run(triangle):
    assert isinstance(triangle, profiles.Profile)
    box = load_object("box")
    gs = GraspSet(np.full((1, 4), -1), BOX_P[None], BOX_N[None], object="box")
    shake = ShakeConfig(profile="triangle", magnitudes=(0.2, 50.0), window_s=0.3,
                        capacities=())
    df = shake_grasps(box, gs, SceneConfig(), shake)
    trials = df[~df.control]
    assert (trials.profile == "triangle").all() and trials.settled.all()
    held = trials.groupby("magnitude").held.mean()
    assert held[0.2] == 1.0       # a fifth of the grip along any axis: held
    assert held[50.0] < 0.5       # fifty times the grip: most directions lost
    from harness.cli.app import build_parser
    shake_cli = build_parser()._subparsers._group_actions[0].choices["shake"]
    assert "triangle" in shake_cli.format_help()
    with pytest.raises(Exception, match="choose one of step, ramp, shake, triangle"):
        ShakeConfig(profile="trianlge")


def test_a_subclass_that_changes_only_the_load_drives_the_trial_bitwise():
    """The registry's plumbing: a step at half the load is, step for step, the step."""
    class HalfStep(profiles.PROFILES["step"].__class__):
        name = "half_step"

        def initial_load(self, magnitude, n_rise):
            return None if n_rise else 0.5 * magnitude

        def load(self, c, dt, magnitude, done, k, n_rise):
            k, value = super().load(c, dt, magnitude, done, k, n_rise)
            return k, 0.5 * value

    profiles.register_profile(HalfStep)
    try:
        box = load_object("box")
        sim, rec = settle_grasp(box, BOX_P, BOX_N, SceneConfig(), ShakeConfig(window_s=0.3))
        assert rec["status"] == "settled"
        for u in np.eye(6)[[0, 2, 4]]:
            for m in (0.5, 3.0):
                assert sim.trial(u, 2 * m, "half_step") == sim.trial(u, m, "step")
    finally:
        del profiles.PROFILES["half_step"]
