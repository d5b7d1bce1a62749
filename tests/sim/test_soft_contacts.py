"""Soft-finger contacts in the scene (condim 4, torsional friction) and in the metrics.

The physics check is the two-contact pinch of a box: two fingertips at the centre of each
+-x face, pressing equally (the ``equal`` controller, which needs no force closure). Point
contacts on the pinch axis have no moment about it, so any torque about x turns the box;
soft contacts resist up to the sum over contacts of torsion_m x normal force, i.e.
4 torsion_m grip, which is 4 torsion_m / rho in grip units of the rho-scaled wrench space
(docs/protocol.md, "Soft-finger contacts").
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.analytic.metrics import ScoreConfig, score_grasps
from harness.analytic.soft_finger import soft_capacity, soft_epsilon_l1
from harness.core.errors import ConfigError
from harness.core.testing import assert_finite
from harness.geometry.loading import load_object
from harness.sim.bisection import bisect
from harness.sim.disturbances import disturbance_directions
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig, build_scene, with_contact_model
from harness.sim.shake import _capacities, settle_grasp, shake_grasps

# Two tips at the centre of each +-x face of the box (10 x 6 x 4 cm, centred at its com):
# they do not collide with each other, so the pinch has two contact points.
PINCH_P = np.array([[0.05, 0.0, 0.0], [0.05, 0.0, 0.0], [-0.05, 0.0, 0.0],
                    [-0.05, 0.0, 0.0]])
PINCH_N = np.array([[1.0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]])
# Four distinct contacts on the box's +-x faces (tests/sim/test_scene.py's grasp).
BOX_P = np.array([[0.05, 0.015, 0.01], [0.05, -0.015, -0.01],
                  [-0.05, 0.015, -0.01], [-0.05, -0.015, 0.01]])
TX = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def box():
    return load_object("box")


def _model_bytes(model) -> bytes:
    import mujoco
    buf = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


def test_default_scene_is_todays_point_contact(box):
    """Default: condim 3 and friction (mu, 0, 0) on every geom, and torsion_m does not
    reach a point-contact scene (the compiled model is byte for byte the same)."""
    cfg = SceneConfig()
    assert (cfg.contact_model, cfg.condim) == ("point", 3)
    model, _ = build_scene(box, BOX_P, PINCH_N, cfg)
    assert np.all(model.geom_condim == 3)
    assert np.all(model.geom_friction == np.array([0.5, 0.0, 0.0]))
    other, _ = build_scene(box, BOX_P, PINCH_N, SceneConfig(torsion_m=0.02))
    assert _model_bytes(other) == _model_bytes(model)


def test_soft_scene_has_condim_4_and_torsion_on_tips_and_parts(box):
    import mujoco
    cfg = dataclasses.replace(with_contact_model(SceneConfig(mu=0.4), "soft"), torsion_m=0.002)
    assert cfg.condim == 4
    model, info = build_scene(box, BOX_P, PINCH_N, cfg)
    geoms = np.r_[info.finger_geoms, info.object_geoms]
    assert len(geoms) == model.ngeom
    assert np.all(model.geom_condim[geoms] == 4)
    assert np.all(model.geom_friction[geoms] == np.array([0.4, 0.002, 0.0]))
    # the contacts MuJoCo makes carry the same values (max over the two geoms)
    sim, rec = settle_grasp(box, BOX_P, PINCH_N, cfg, ShakeConfig())
    assert rec["status"] == "settled"
    d = sim.d
    assert d.ncon >= 4 and np.all(d.contact.dim[:d.ncon] == 4)
    assert np.allclose(d.contact.friction[:d.ncon, :3], [0.4, 0.4, 0.002], rtol=0, atol=0)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


@pytest.mark.parametrize("kw, key", [
    ({"contact_model": "soft"}, "condim = 3 does not fit contact_model = 'soft'"),
    ({"condim": 4}, "condim = 4 does not fit contact_model = 'point'"),
    ({"contact_model": "soft", "condim": 6}, "rolling friction"),
    ({"contact_model": "hard"}, "contact_model"),
    ({"torsion_m": -0.001}, "torsion_m"),
])
def test_inconsistent_contact_settings_are_refused(kw, key):
    with pytest.raises(ConfigError, match=key):
        SceneConfig(**kw)


def test_pinch_torque_point_drops_soft_holds_below_capacity_and_breaks_at_it(box):
    """THE PINCH: torque about the pinch axis. Point contacts drop it at half the soft
    capacity; soft contacts hold 0.5x and drop 2x the analytic capacity, and their
    bisected break lies within 2 % of it (measured: 0.998-1.000)."""
    shake = ShakeConfig.of(controller="equal")
    cap = None
    for model in ("point", "soft"):
        scene = with_contact_model(SceneConfig(), model)
        cap = 4.0 * scene.torsion_m / box.rho          # grip units (module docstring)
        sim, rec = settle_grasp(box, PINCH_P, PINCH_N, scene, shake)
        assert rec["status"] == "settled"
        for sign in (1.0, -1.0):
            half = sim.trial(sign * TX, 0.5 * cap)
            if model == "point":
                assert not half["held"] and half["rotation_deg"] > shake.tolerances.rotation_tol_deg
                continue
            assert half["held"] and half["rotation_deg"] < 0.1, half
            double = sim.trial(sign * TX, 2.0 * cap)
            assert not double["held"] and double["rotation_deg"] > shake.tolerances.rotation_tol_deg
    lo, hi, _, _ = bisect(lambda m: sim.trial(TX, m, shake.disturbance.profile), 2.0 * cap, 7)
    assert 0.98 * cap <= lo < hi <= 1.02 * cap


def test_capacity_column_l1_soft_is_the_pinch_torsion_capacity(box):
    """capacity_l1_soft along +-tx is 4 torsion_m / rho (grip units), capacity_l1 0 there;
    the trial table agrees: the point scene drops +-tx at 0.5x, the soft scene holds."""
    scene = with_contact_model(SceneConfig(), "soft")
    cap = 4.0 * scene.torsion_m / box.rho
    shake = ShakeConfig.of(controller="equal", magnitudes=(0.5 * cap,),
                           capacities=("l1", "l1_soft"), control_trial=False)
    from harness.core.grasps import GraspSet
    gs = GraspSet(-np.ones((1, 4), int), PINCH_P[None], PINCH_N[None], object="box")
    rows = {}
    for model in ("point", "soft"):
        df = shake_grasps(box, gs, with_contact_model(SceneConfig(), model), shake)
        rows[model] = df.set_index("direction")
    soft = rows["soft"]
    for d in ("+tx", "-tx"):
        assert soft.loc[d, "capacity_l1_soft"] == pytest.approx(cap, rel=1e-7)
        assert soft.loc[d, "capacity_l1"] == 0.0
        assert bool(soft.loc[d, "held"]) and not bool(rows["point"].loc[d, "held"])
    assert rows["point"]["capacity_l1_soft"].equals(soft["capacity_l1_soft"])
    assert soft["capacity_l1_circ"].isna().all()


def test_capacity_l1_soft_is_for_the_trial_direction_on_asymmetric_grasps(rng):
    """The columns answer for the same disturbance: with torsion 0 the soft-finger cone is
    the 8-edge point cone, so capacity_l1_soft equals capacity_l1 in every direction of
    asymmetric grasps (a sign slip shows as capacity_l1 of the opposite direction)."""
    obj = load_object("l_shape")
    s = obj.surface_samples(300, seed=3)
    shake = ShakeConfig.of(capacities=("l1", "l1_soft"))
    scene = dataclasses.replace(with_contact_model(SceneConfig(), "soft"), torsion_m=0.0)
    dirs = np.vstack([disturbance_directions(shake, 0)[0], rng.normal(size=(20, 6))])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    differ = 0
    for _ in range(6):
        i = rng.choice(len(s.points), 4, replace=False)
        c = _capacities(s.points[i], s.normals[i], obj.center_mass, obj.rho, 0.5, dirs,
                        scene, shake)
        assert_finite(c["capacity_l1"], c["capacity_l1_soft"])
        assert np.allclose(c["capacity_l1_soft"], c["capacity_l1"], rtol=1e-7, atol=1e-9)
        back = _capacities(s.points[i], s.normals[i], obj.center_mass, obj.rho, 0.5, -dirs,
                           scene, shake)["capacity_l1"]
        differ += int(not np.allclose(back, c["capacity_l1"], rtol=1e-3, atol=1e-6))
    assert differ >= 3       # the grasps are asymmetric: +u and -u capacities differ


def test_l1_soft_metric_columns(box, rng):
    """eps_l1_soft is soft_epsilon_l1 at the config's mu, m and torsion_m (the screen only
    skips hulls), >= eps_l1, equal to it with torsion 0; torsion_m is recorded."""
    face = rng.integers(0, len(box.mesh.faces), 160)
    bary = rng.dirichlet(np.ones(3), 160)
    pts = np.einsum("gk,gkc->gc", bary, box.mesh.triangles[face])
    p, n = pts.reshape(40, 4, 3), box.mesh.face_normals[face].reshape(40, 4, 3)
    cfg = ScoreConfig(metrics=("l1", "l1_soft"), torsion_m=0.002, mu=0.4)
    s = score_grasps(p, n, box.center_mass, box.rho, cfg)
    ref = soft_epsilon_l1(p, n, box.center_mass, box.rho, 0.4, 0.002)
    assert np.array_equal(s.eps_l1_soft, ref) and np.isfinite(ref).all()
    assert np.all(s.eps_l1_soft >= s.eps_l1 - 1e-12) and np.any(s.eps_l1_soft > s.eps_l1)
    assert np.array_equal(s.fc_soft, s.eps_l1_soft > 1e-9)
    cols = s.to_columns()
    assert np.all(cols["torsion_m"] == 0.002) and "eps_l1_soft" in cols
    zero = score_grasps(p, n, box.center_mass, box.rho, dataclasses.replace(cfg, torsion_m=0.0))
    assert np.allclose(zero.eps_l1_soft, zero.eps_l1, rtol=0, atol=1e-12)
    assert "eps_l1_soft" not in score_grasps(p, n, box.center_mass, box.rho).to_columns()
    # the analytic pinch capacity the simulation brackets above
    cap = soft_capacity(PINCH_P, PINCH_N, box.center_mass, box.rho, 0.5, 0.001, TX[None])
    assert cap[0] == pytest.approx(0.001 / box.rho, rel=1e-7)


def test_contact_model_keys_reach_the_simulation_section():
    """[simulation] contact_model / torsion_m / condim load, and config.toml round-trips."""
    from harness.experiment.config import config_from_dict, to_toml
    raw = {"objects": {"names": ["box"]}, "planner": {"max_iterations": 10},
           "simulation": {"contact_model": "soft", "condim": 4, "torsion_m": 0.002}}
    cfg = config_from_dict(raw)
    assert (cfg.scene.contact_model, cfg.scene.condim, cfg.scene.torsion_m) == ("soft", 4, 0.002)
    import tomllib
    again = config_from_dict(tomllib.loads(to_toml(cfg)))
    assert again.scene == cfg.scene
    alone = config_from_dict({**raw, "simulation": {"contact_model": "soft"}})
    assert alone.scene.condim == 4                   # the model's condim follows
    with pytest.raises(ConfigError, match="simulation.condim"):
        config_from_dict({**raw, "simulation": {"contact_model": "soft", "condim": 3}})
