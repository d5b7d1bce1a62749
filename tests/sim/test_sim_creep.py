"""Creep (issue 9): with no disturbance, planned asymmetric force-closure grasps must stay
put. Soft contacts let a loaded tip creep tangentially; the scene's noslip pass
(``SceneConfig.noslip_iterations``, docs/protocol.md) removes it. The symmetric box grasp
does not creep even without it, so the test uses planned near_cm L-shape grasps."""

from __future__ import annotations

import numpy as np
import pytest

from harness.analytic.metrics import ScoreConfig, score_grasps
from harness.core.testing import assert_finite
from harness.geometry.decomposition import decompose
from harness.geometry.loading import load_object
from harness.planners import PlanConfig, plan_grasps
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig
from harness.sim.shake import settle_grasp

# Deterministic planner budget (iterations, not wall time; small enumeration per point).
PLAN = PlanConfig(strategy="near_cm", samples=300, max_iterations=8, max_grasps=8,
                  enumerate_limit=2000, time_limit_s=600.0)
WINDOW_S = 2.0
# Issue 9: creep below 0.1 deg/s and 0.1 mm/s, i.e. < 0.2 deg and < 0.2 mm in 2 s.
ROT_LIMIT_DEG, TRANS_LIMIT_M = 0.2, 0.2e-3


@pytest.fixture(scope="module")
def l_shape_grasps():
    obj = load_object("l_shape")
    ss = obj.surface_samples(PLAN.samples, PLAN.sample_method, 0)
    gs = plan_grasps(obj, ss, PLAN, np.random.default_rng(0))
    assert len(gs) == 8 and gs.stats["stopped_by"] != "time_limit"
    sc = score_grasps(gs.points, gs.normals, obj.center_mass, obj.rho, ScoreConfig(mu=0.5))
    assert sc.force_closure.all()
    return obj, gs, decompose(obj)


def _creep(obj, gs, dec, scene: SceneConfig) -> np.ndarray:
    """(G, 4): rotation deg, translation m, largest tip slip m and steps simulated over a
    2 s control trial (fewer steps: the object left early)."""
    shake = ShakeConfig.of(window_s=WINDOW_S)
    out = []
    for g in range(len(gs)):
        sim, rec = settle_grasp(obj, gs.points[g], gs.normals[g], scene, shake, dec,
                                int(gs.grasp_ids[g]))
        assert rec["status"] == "settled", (g, rec)
        res = sim.trial(np.zeros(6), 0.0, "step")
        out.append((res["rotation_deg"], res["translation_m"], res["max_slip_m"],
                    res["sim_steps"]))
    return np.array(out)


def test_planned_asymmetric_grasps_do_not_creep(l_shape_grasps):
    obj, gs, dec = l_shape_grasps
    # Asymmetric: the planned contacts are not symmetric about the centre of mass.
    r = gs.points - obj.center_mass
    assert np.all(np.linalg.norm(r.sum(axis=1), axis=1) > 0.005)
    c = _creep(obj, gs, dec, SceneConfig())
    assert_finite(c)
    assert np.all(c[:, 0] < ROT_LIMIT_DEG), c[:, 0]
    assert np.all(c[:, 1] < TRANS_LIMIT_M), c[:, 1]
    assert np.all(c[:, 2] < TRANS_LIMIT_M), c[:, 2]    # the tips do not slide either
    assert np.all(c[:, 3] == round(WINDOW_S / SceneConfig().timestep_s))   # full window


def test_without_noslip_the_same_grasps_creep(l_shape_grasps):
    """The test above is sensitive: without the noslip pass these grasps creep past it."""
    obj, gs, dec = l_shape_grasps
    c = _creep(obj, gs, dec, SceneConfig(noslip_iterations=0))
    assert_finite(c)
    assert np.max(c[:, 0]) > ROT_LIMIT_DEG and np.max(c[:, 1]) > TRANS_LIMIT_M, c
