"""Ramp vs bisect (issue 9): the ramp profile finds each direction's breaking magnitude in
one trial; it must agree with bisection of held steps, and cost far fewer steps.

Both load the grasp quasi-statically: the ramp grows at ``ramp_rate`` and the bisection's
steps rise at the same rate (``step_rise_rate``) before their window. An instantaneous
step is a shock load (it rings and slips earlier; docs/protocol.md has the numbers)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from harness.analytic.metrics import ScoreConfig, score_grasps
from harness.geometry.decomposition import decompose
from harness.geometry.loading import load_object
from harness.planners import PlanConfig, plan_grasps
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig
from harness.sim.shake import shake_grasps

PLAN = PlanConfig(strategy="uniform", samples=300, max_iterations=10, max_grasps=10,
                  enumerate_limit=2000, time_limit_s=600.0)


@pytest.fixture(scope="module")
def box_grasps():
    obj = load_object("box")
    ss = obj.surface_samples(PLAN.samples, PLAN.sample_method, 0)
    gs = plan_grasps(obj, ss, PLAN, np.random.default_rng(0))
    assert len(gs) == 10
    assert score_grasps(gs.points, gs.normals, obj.center_mass, obj.rho,
                        ScoreConfig(mu=0.5)).force_closure.all()
    return obj, gs, decompose(obj)


def _ramp_and_bisect(obj, gs, dec):
    rate = ShakeConfig().disturbance.ramp_rate
    ramp = shake_grasps(obj, gs, SceneConfig(), ShakeConfig.of(profile="ramp",
                                                            control_trial=False), dec)
    bis = shake_grasps(obj, gs, SceneConfig(), ShakeConfig.of(
        mode="bisect", bisect_iters=6, step_rise_rate=rate, control_trial=False), dec)
    return ramp, bis


@pytest.fixture(scope="module")
def ramp_bisect(box_grasps):
    return _ramp_and_bisect(*box_grasps)


@pytest.mark.slow
def test_ramp_break_lies_in_the_bisect_bracket(ramp_bisect):
    """10 FC grasps x 12 directions: the ramp's break in [lo - 5 %, hi + 5 %] of
    bisection's bracket."""
    ramp, bis = ramp_bisect
    assert ramp.settled.all() and len(ramp) == 120 == len(bis)
    brk_r = ramp.break_magnitude.fillna(ShakeConfig().disturbance.ramp_max).to_numpy()
    lo = bis.magnitude.to_numpy()
    hi = bis.break_magnitude.fillna(ShakeConfig().disturbance.bisect_max).to_numpy()
    ok = (brk_r >= 0.95 * lo) & (brk_r <= 1.05 * hi)
    assert ok.all(), pd.DataFrame({"dir": bis.direction, "lo": lo, "hi": hi, "ramp": brk_r})[~ok]


@pytest.mark.slow
def test_ramp_is_close_to_the_bracket_and_cheap(ramp_bisect):
    """The ramp is never below the bracket by more than 5 %, its median relative to the
    bracket's midpoint is within 5 %, and it takes < 1/5 of the bisection's steps."""
    ramp, bis = ramp_bisect
    brk_r = ramp.break_magnitude.fillna(ShakeConfig().disturbance.ramp_max).to_numpy()
    lo = bis.magnitude.to_numpy()
    hi = bis.break_magnitude.fillna(ShakeConfig().disturbance.bisect_max).to_numpy()
    assert np.all(np.isfinite(brk_r)) and np.all(brk_r >= 0.95 * lo)
    assert abs(np.median(brk_r / (0.5 * (lo + hi))) - 1) < 0.05
    assert ramp.sim_steps.sum() < bis.sim_steps.sum() / 5
