"""Protocol invariances (issue 9): a grasp that holds only because the window is short is
not held, the result is converged in dt, and breaking magnitudes in grip units do not
depend on the grip force (servo stiffnesses and limits scale with it; Coulomb friction is
homogeneous). Planned grasps on the box and the L-shape, median over grasps x 12 axes."""

from __future__ import annotations

import numpy as np
import pytest

from harness.geometry.decomposition import decompose
from harness.geometry.loading import load_object
from harness.planners import PlanConfig, plan_grasps
from harness.sim.hand import HandConfig
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig
from harness.sim.shake import shake_grasps

OBJECTS = ("box", "l_shape")


def _planned(name: str, count: int):
    cfg = PlanConfig(strategy="uniform", samples=300, max_iterations=10, max_grasps=count,
                     enumerate_limit=2000, time_limit_s=600.0)
    obj = load_object(name)
    ss = obj.surface_samples(cfg.samples, cfg.sample_method, 0)
    gs = plan_grasps(obj, ss, cfg, np.random.default_rng(0))
    assert len(gs) == count
    return obj, gs, decompose(obj)


@pytest.fixture(scope="module")
def planned6():
    return {n: _planned(n, 6) for n in OBJECTS}


def _median_bisect(obj, gs, dec, scene=None, **shake) -> float:
    """Median over settled grasps x axes of the bisection bracket's midpoint (x grip)."""
    kw = dict(mode="bisect", bisect_iters=7, control_trial=False)
    kw.update(shake)
    df = shake_grasps(obj, gs, scene or SceneConfig(), ShakeConfig.of(**kw), dec)
    assert df.settled.all()
    hi = df.break_magnitude.fillna(kw.get("bisect_max", ShakeConfig().disturbance.bisect_max))
    mid = 0.5 * (df.magnitude + hi).to_numpy()
    assert np.all(np.isfinite(mid))
    return float(np.median(mid))


@pytest.mark.slow
@pytest.mark.parametrize("name", OBJECTS)
def test_doubling_the_window_and_halving_dt_change_the_median_break_below_3pct(planned6,
                                                                              name):
    obj, gs, dec = planned6[name]
    ref = _median_bisect(obj, gs, dec)
    assert 0.1 < ref < 4.0
    longer = _median_bisect(obj, gs, dec, window_s=2.0)
    finer = _median_bisect(obj, gs, dec, scene=SceneConfig(timestep_s=0.001))
    assert abs(longer / ref - 1) < 0.03, (ref, longer)
    assert abs(finer / ref - 1) < 0.03, (ref, finer)


@pytest.mark.slow
@pytest.mark.parametrize("name", OBJECTS)
def test_grip_force_leaves_the_median_ramp_break_in_grip_units_within_5pct(name):
    """Quasi-static loading (the ramp): grip 5, 10, 20 N."""
    obj, gs, dec = _planned(name, 8)
    med = {}
    for grip in (5.0, 10.0, 20.0):
        df = shake_grasps(obj, gs, SceneConfig(hand=HandConfig(grip_force_n=grip)),
                          ShakeConfig.of(profile="ramp", control_trial=False), dec)
        assert df.settled.all()
        med[grip] = float(np.median(df.break_magnitude.fillna(ShakeConfig().disturbance.ramp_max)))
    assert 0.1 < med[10.0] < 4.0
    assert abs(med[5.0] / med[10.0] - 1) < 0.05, med
    assert abs(med[20.0] / med[10.0] - 1) < 0.05, med


@pytest.mark.slow
@pytest.mark.parametrize("name", OBJECTS)
def test_grip_force_moves_the_median_step_break_in_grip_units_by_at_most_12pct(planned6,
                                                                             name):
    """Modelling statement (docs/protocol.md, "Grip force and instantaneous steps"):
    bisection of INSTANTANEOUS steps, 6 planned grasps x 12 axes, grip 5 / 20 N vs 10 N.
    The object's inertia does not scale with the grip, so a shock load's dynamic response
    in grip units does: measured box x0.985 / x0.941, l_shape x1.096 / x1.019 (bracket
    4 / 2**7 = 0.031 grip, ~4 % of these medians). Quasi-static loading (the ramp, test
    above) stays within 5 %. Slow: 3 x 72 bisections per object."""
    obj, gs, dec = planned6[name]
    ref = _median_bisect(obj, gs, dec)
    assert 0.1 < ref < 4.0
    for grip in (5.0, 20.0):
        m = _median_bisect(obj, gs, dec, scene=SceneConfig(hand=HandConfig(grip_force_n=grip)))
        assert abs(m / ref - 1) < 0.12, (grip, ref, m)
