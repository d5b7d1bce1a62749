"""Answers in physical units (harness.sim.gravity_multiple): the largest multiple of the
weight a grasp holds per axis, the shake in g, and their analytic counterpart, on the box.

The box (0.1 x 0.06 x 0.04 m, 0.12 kg, weight 1.18 N) held by the antipodal pinch BOX_P
(two tips on each x face) at grip 10 N: along y and z only friction holds it, at most
mu x (sum of normals) = 0.5 x 40 N = 20 N = 17.0 g, the L1 circular capacity exactly;
along x the pushing tips press harder and the opposite ones relax by kp x (1 cm at most:
the translation tolerance = the squeeze depth), at most 4 grip = 40 N = 34.0 g, the L1
capacity (all of the normal budget on the pushing side).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from harness.core.errors import ConfigError
from harness.core.grasps import GraspSet
from harness.experiment.pipeline import add_outcomes
from harness.geometry.loading import load_object
from harness.sim import gravity_multiple as gm
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import GRAVITY_MPS2, SceneConfig
from harness.sim.shake import TRIAL_COLUMNS, settle_grasp, shake_grasps

BOX_P = np.array([[0.05, 0.015, 0.01], [0.05, -0.015, -0.01],
                  [-0.05, 0.015, -0.01], [-0.05, -0.015, 0.01]])
BOX_N = np.array([[1.0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]])
# the only other trials: the object's weight along the six axes (cheap, 75 steps each)
BASE = dict(directions="gravity", control_trial=False, capacities=())
# mu = 0.02: the friction-limited axes hold 4 x 0.02 x 10 N = 0.8 N = 0.68 g (< 1 g)
WEAK_MU = 0.02


@pytest.fixture(scope="module")
def box():
    return load_object("box")


def _one(p, n) -> GraspSet:
    return GraspSet(np.full((1, 4), -1), np.asarray(p)[None], np.asarray(n)[None],
                    object="box")


@pytest.fixture(scope="module")
def strong(box):
    """The FC pinch at mu 0.5: bracket [0, 40] g, 5 halvings (1.25 g), steps rising at
    2 grip/s: 4x cheaper than the default 0.5 and, on this grasp, the same brackets on
    all six axes (docs/protocol.md, "Answers in physical units")."""
    return shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(), ShakeConfig.of(
        **BASE, g_multiples=True, g_max=40.0, g_iters=5, g_rise_rate=2.0))


def test_fc_box_pinch_holds_its_analytic_capacity_within_10_percent(strong, box):
    rows = strong[strong.direction.isin(gm.G_LABELS)]
    assert list(rows.direction) == list(gm.G_LABELS)
    cap = rows.g_capacity.to_numpy()
    # closed forms: 4 grip / (m g) along x, mu 4 grip / (m g) along y and z
    w = box.mass * GRAVITY_MPS2
    np.testing.assert_allclose(cap, np.array([40, 40, 20, 20, 20, 20]) / w, rtol=1e-4)
    held, brk = rows.g_multiple.to_numpy(), rows.g_break.to_numpy()
    assert np.all(np.isfinite(held)) and np.all(np.isfinite(brk))
    assert np.all(held >= 0.9 * cap) and np.all(held <= 1.1 * cap), (held, cap)
    assert np.allclose(brk - held, 40.0 / 2**5)
    # the magnitude column is the same load in grip units
    np.testing.assert_allclose(rows.magnitude, held * w / 10.0)
    # a direction whose load held for the whole window reports it, not a break status
    assert (rows.profile == "step").all()


def test_grasps_columns_only_when_the_feature_ran(strong, box):
    grasps = pd.DataFrame({"grasp_id": [int(strong.grasp_id.iloc[0])]})
    g = add_outcomes(grasps, strong)
    cols = [f"g_hold_{a}" for a in gm.AXES]
    assert g["g_hold_min"].iloc[0] == pytest.approx(g[cols].iloc[0].min())
    assert g["g_capacity_min"].iloc[0] == pytest.approx(20 / (box.mass * GRAVITY_MPS2),
                                                        rel=1e-4)
    # the g rows are not hold trials: the counts are the six weight trials'
    assert g["trials"].iloc[0] == 6
    plain = add_outcomes(grasps, strong[~strong.direction.isin(gm.G_LABELS)]
                         .drop(columns=gm.G_TRIAL_COLUMNS))
    assert not any(c.startswith("g_") for c in plain.columns)


def test_with_execution_noise_the_multiple_is_the_median_over_settled_executions(box):
    """K executions are K attempts that land differently: each axis's g_hold is the median
    of the settled executions' multiples, g_shake_held the fraction of settled executions
    that held all six shakes (not the first execution's values)."""
    shake = ShakeConfig.of(**BASE, g_multiples=True, g_max=40.0, g_iters=6, g_rise_rate=2.0,
                        shake_amplitude_g=17.0, executions=5,
                        execution_noise_position_m=0.003, execution_noise_approach_deg=8.0)
    df = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(), shake)
    g = add_outcomes(pd.DataFrame({"grasp_id": [int(df.grasp_id.iloc[0])]}), df)
    rows = df[df.direction.isin(gm.G_LABELS)]
    assert rows.execution.nunique() == 5
    per = rows.pivot_table(index="execution", columns="direction", values="g_multiple",
                           dropna=False)
    assert per.notna().any(axis=None)
    for lab, ax in zip(gm.G_LABELS, gm.AXES, strict=True):
        assert g[f"g_hold_{ax}"].iloc[0] == pytest.approx(np.nanmedian(per[lab]))
    assert np.isfinite(g["g_hold_min"].iloc[0])
    # the executions differ, and on some axis the first one's value is another answer
    assert any(per[lab].dropna().iloc[0] != np.nanmedian(per[lab]) for lab in gm.G_LABELS)
    # the g rows are not hold trials: with only the six weight trials, every settled
    # execution held (the 17 g shakes that break some would otherwise count)
    from harness.experiment.execution_outcomes import add_execution_outcomes
    ex = add_execution_outcomes(g, df)
    assert ex["executions_held"].iloc[0] == ex["executions_settled"].iloc[0] > 0
    sh = df[df.direction.isin(gm.SHAKE_LABELS)].groupby("execution").agg(
        held=("held", "all"), settled=("settled", "all"))
    want = sh[sh.settled].held.mean()
    assert 0 < want < 1          # some executions held all six 17 g shakes, some did not
    assert g["g_shake_held"].iloc[0] == pytest.approx(want)


def test_friction_only_downwards_holds_less_than_one_g(box):
    """At mu 0.02 nothing but friction holds the pinch against -z: 0.68 g analytic."""
    df = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(mu=WEAK_MU), ShakeConfig.of(
        **BASE, g_multiples=True, g_max=2.0, g_iters=5))
    mz = df[df.direction == "g_mz"].iloc[0]
    assert mz.g_capacity == pytest.approx(4 * WEAK_MU * 10 / (box.mass * GRAVITY_MPS2),
                                          rel=1e-4)
    assert 0.9 * mz.g_capacity <= mz.g_multiple < 1.0 and mz.g_break <= 1.1 * mz.g_capacity
    assert not mz.held or mz.g_multiple > 0
    g = add_outcomes(pd.DataFrame({"grasp_id": [int(mz.grasp_id)]}), df)
    assert g["g_hold_min"].iloc[0] < 1.0


def test_with_gravity_on_a_grasp_under_one_g_never_settles_so_gravity_is_off(box):
    """Why the g bisection runs with gravity off: with gravity on, the friction-only pinch
    at mu 0.02 (0.68 g) cannot hold its own weight through the settle, so its answer
    below 1 g would be `settle_failed`, not a number; at mu 0.03 (1.02 g) it settles. With
    gravity off the same grasp settles and its multiple is measured (previous test)."""
    shake = ShakeConfig.of(**BASE)
    for mu, gravity, status in ((WEAK_MU, True, "settle_failed"), (0.03, True, "settled"),
                                (WEAK_MU, False, "settled")):
        _, rec = settle_grasp(box, BOX_P, BOX_N, SceneConfig(mu=mu, gravity=gravity), shake)
        assert rec["status"] == status, (mu, gravity, rec["status"])


def test_bisection_is_consistent_the_multiple_holds_and_one_step_more_fails(box):
    """Re-run from the same settled state: the reported multiple holds, + resolution fails."""
    shake = ShakeConfig.of(**BASE, g_multiples=True, g_max=2.0, g_iters=4)
    scene = SceneConfig(mu=WEAK_MU)
    sim, rec = settle_grasp(box, BOX_P, BOX_N, scene, shake)
    assert rec["status"] == "settled"
    weight = box.mass * GRAVITY_MPS2 / scene.hand.grip_force_n
    u = gm.force_axes()[5]                                   # -z
    lo, hi, res_lo, res_hi = gm.bisect_g(sim, u, weight, shake)
    assert 0 < lo < hi == pytest.approx(lo + 2.0 / 2**4)
    rise = shake.g.g_rise_rate
    assert sim.trial(u, lo * weight, "step", rise_rate=rise)["held"]
    assert not sim.trial(u, hi * weight, "step", rise_rate=rise)["held"]
    assert sim.trial(u, 0.5 * lo * weight, "step", rise_rate=rise)["held"]   # monotone below


def test_two_g_shake_at_3_hz_survives_along_x_not_along_z(box):
    """One config: 2 g at 3 Hz. The weak pinch holds 34 g along x (normal forces) and
    0.68 g along z (friction): it survives the x shakes and not the z ones."""
    df = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(mu=WEAK_MU), ShakeConfig.of(
        **BASE, profile="shake", shake_amplitude_g=2.0, shake_frequency_hz=3.0,
        window_s=0.4))
    rows = df[df.direction.isin(gm.SHAKE_LABELS)].set_index("direction")
    assert (rows.profile == "shake").all() and (rows.g_multiple == 2.0).all()
    assert rows.loc["shake_px", "held"] and rows.loc["shake_mx", "held"]
    assert not rows.loc["shake_pz", "held"] and not rows.loc["shake_mz", "held"]
    peak = 2.0 * box.mass * GRAVITY_MPS2
    assert rows.loc["shake_pz", "fz"] == pytest.approx(peak)
    g = add_outcomes(pd.DataFrame({"grasp_id": [int(df.grasp_id.iloc[0])]}), df)
    assert g["g_shake_held"].iloc[0] == 0.0


def test_tips_on_the_top_face_never_settle_their_own_outcome_not_zero_g(box):
    """Four tips pressing down on the top face: with gravity off nothing balances them,
    the squeeze pushes the box away. Decided before any load: NaN multiples, not 0 g."""
    p = np.array([[0.03, 0.02, 0.02], [0.03, -0.02, 0.02], [-0.03, 0.02, 0.02],
                  [-0.03, -0.02, 0.02]])
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    df = shake_grasps(box, _one(p, n), SceneConfig(), ShakeConfig.of(**BASE, g_multiples=True))
    rows = df[df.direction.isin(gm.G_LABELS)]
    assert not rows.settled.any() and rows.g_multiple.isna().all()
    assert set(rows.status) <= {"settle_failed", "settle_unstable", "no_contact", "jammed"}
    assert np.all(np.isfinite(rows.g_capacity))
    g = add_outcomes(pd.DataFrame({"grasp_id": [int(df.grasp_id.iloc[0])]}), df)
    assert math.isnan(g["g_hold_min"].iloc[0])


def test_config_defaults_off_and_gravity_on_refused(box):
    c = ShakeConfig()
    assert not gm.enabled(c) and c.g.shake_amplitude_g == 0.0
    with pytest.raises(ConfigError, match="gravity = false"):
        shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(gravity=True),
                     ShakeConfig.of(**BASE, g_multiples=True))
    for bad in (dict(g_max=0.0), dict(g_iters=0), dict(g_rise_rate=-1.0),
                dict(shake_amplitude_g=-2.0), dict(g_multiples="yes")):
        with pytest.raises(ConfigError):
            ShakeConfig.of(**bad)
    # off: the trial table has exactly today's columns
    df = shake_grasps(box, _one(BOX_P, BOX_N), SceneConfig(), ShakeConfig.of(**BASE,
                                                                          window_s=0.05))
    assert list(df.columns) == TRIAL_COLUMNS


def test_report_section_counts_settled_grasps_with_a_wilson_interval():
    from harness.core.stats import wilson_interval
    from harness.report.gravity import g_numbers, g_section
    cols = {f"g_hold_{a}": [2.0, 0.5, np.nan, 3.0] for a in gm.AXES}
    g = pd.DataFrame({"strategy": ["a", "a", "a", "b"], **cols,
                      "g_hold_min": [2.0, 0.5, np.nan, 3.0],
                      "g_capacity_min": [4.0, 1.0, 2.0, 5.0]})
    rows = {r["strategy"]: r for r in g_numbers(g)["rows"]}
    assert (rows["a"]["hold_1g_all"], rows["a"]["settled"], rows["a"]["not_settled"]) == (1, 2, 1)
    assert rows["a"]["ci"] == pytest.approx(list(wilson_interval(1, 2)))
    assert rows["a"]["median_g_hold_min"] == pytest.approx(1.25)
    text = "\n".join(g_section({"g_multiple": g_numbers(g)}))
    assert "| a | 1 of 2 grasps |" in text and "| b | 1 of 1 grasps |" in text
    assert g_numbers(g.drop(columns="g_hold_min")) == {} and g_section({}) == []
