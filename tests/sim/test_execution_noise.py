"""Execution noise (harness.sim.execution): σ = 0 is today's trial table bitwise, the
draws are seeded and reproducible, the landed tips lie on the collision surface with the
requested σ's, and a face-centre box grasp survives small errors that make a grasp whose
contacts sit 0.5 mm from an edge miss the face."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from harness.core.grasps import GraspSet
from harness.geometry.collision import part_planes, union_signed_distance
from harness.geometry.decomposition import decompose
from harness.geometry.loading import load_object
from harness.sim.execution import EXECUTION_COLUMNS, draw_execution, rotation_matrix
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig, object_parts
from harness.sim.shake import TRIAL_COLUMNS, shake_grasps

# Box 10 x 6 x 4 cm, com at the origin. Two antipodal pairs at face centres (+-x, +-y).
SYM_P = np.array([[0.05, 0, 0], [-0.05, 0, 0], [0, 0.03, 0], [0, -0.03, 0]])
SYM_N = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])
# Two pairs on the +-x faces, every contact 0.5 mm from the top or bottom edge (z = +-2 cm).
_Z = 0.0195
EDGE_P = np.array([[0.05, 0.015, _Z], [0.05, -0.015, -_Z], [-0.05, 0.015, -_Z],
                   [-0.05, -0.015, _Z]])
EDGE_N = np.array([[1.0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]])
# Cheap trials: one magnitude in the 12 axes, half-second windows.
FAST = {"magnitudes": (0.25,), "window_s": 0.5}
SMALL = {"execution_noise_position_m": 0.0005, "execution_noise_approach_deg": 2.0}


@pytest.fixture(scope="module")
def box():
    return load_object("box")


@pytest.fixture(scope="module")
def planes(box):
    return part_planes(object_parts(box, decompose(box)))


def _grasps(*pairs) -> GraspSet:
    p = np.stack([a for a, _ in pairs])
    n = np.stack([b for _, b in pairs])
    return GraspSet(np.full((len(p), 4), -1), p, n, object="box")


def test_zero_sigma_executions_are_todays_trials_bitwise(box):
    gs = _grasps((SYM_P, SYM_N), (EDGE_P, EDGE_N))
    today = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(**FAST))
    assert list(today.columns) == TRIAL_COLUMNS       # feature off: no new columns
    twice = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(**FAST, executions=2))
    assert list(twice.columns) == (["grasp_id", "execution"] + TRIAL_COLUMNS[1:]
                                   + list(EXECUTION_COLUMNS))
    assert (twice.execution_offset_m == 0).all()
    for e in (0, 1):
        one = twice[twice.execution == e].drop(columns=["execution", *EXECUTION_COLUMNS])
        pd.testing.assert_frame_equal(one.reset_index(drop=True), today, check_exact=True)
    assert today.held.any()            # (the comparison is over simulated trials)


def test_noise_is_seeded_and_changes_the_trials(box, planes):
    gs = _grasps((SYM_P, SYM_N))
    cfg = ShakeConfig.of(**FAST, **SMALL, execution_noise_pose_m=0.0005,
                      execution_noise_pose_deg=1.0, executions=2, seed=3)
    a = shake_grasps(box, gs, SceneConfig(), cfg)
    b = shake_grasps(box, gs, SceneConfig(), cfg)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    today = shake_grasps(box, gs, SceneConfig(), ShakeConfig.of(**FAST, seed=3))
    for e in (0, 1):
        moved = a[a.execution == e].settle_translation_m.to_numpy()
        assert np.all(np.isfinite(moved))
        assert not np.array_equal(moved, today.settle_translation_m.to_numpy())
    assert a[a.execution == 0].execution_offset_m.iloc[0] \
        != a[a.execution == 1].execution_offset_m.iloc[0]
    # same seed -> the same draw; another seed, grasp or execution -> another draw
    key = int(gs.grasp_ids[0])
    com = box.center_mass
    d0 = draw_execution(SYM_P, SYM_N, com, cfg, planes, key, 0)
    assert np.array_equal(d0.points, draw_execution(SYM_P, SYM_N, com, cfg, planes, key, 0).points)
    for other in (draw_execution(SYM_P, SYM_N, com, dataclasses.replace(cfg, seed=4), planes,
                                 key, 0),
                  draw_execution(SYM_P, SYM_N, com, cfg, planes, key + 1, 0),
                  draw_execution(SYM_P, SYM_N, com, cfg, planes, key, 1)):
        assert np.abs(other.points - d0.points).max() > 1e-5
        assert np.abs(other.approach - d0.approach).max() > 1e-4


def test_landed_tips_lie_on_the_parts_with_the_requested_sigmas(box, planes):
    n_draw = 200
    com = box.center_mass

    def draws(**sig):
        cfg = ShakeConfig.of(**sig)
        return [draw_execution(SYM_P, SYM_N, com, cfg, planes, 11, e) for e in range(n_draw)]

    # landing: on the surface (signed distance ~0), offsets in the face plane with σ per axis
    ex = draws(execution_noise_position_m=0.001)
    pts = np.concatenate([d.points for d in ex])
    assert np.abs(union_signed_distance(pts, planes)[0]).max() < 1e-9
    off = np.stack([d.offset_m for d in ex])                       # (D, 4, 3)
    tang = np.concatenate([off[:, i][:, np.abs(SYM_N[i]) < 0.5] for i in range(4)])
    assert np.abs(np.sqrt(np.mean(tang ** 2)) / 0.001 - 1) < 0.06   # 1600 values
    assert all(np.array_equal(d.approach, SYM_N) for d in ex[:5])   # no tilt drawn
    # approach tilt: exp map of N(0, σ² I₂): θ² / (2 σ²) ~ Exp(1), so RMS(θ) = √2 σ
    ex = draws(execution_noise_approach_deg=3.0)
    theta = np.degrees(np.arccos(np.clip(np.concatenate(
        [np.sum(d.approach * SYM_N, axis=1) for d in ex]), -1, 1)))
    assert np.abs(np.sqrt(np.mean(theta ** 2) / 2) / 3.0 - 1) < 0.06   # 800 tilts
    assert np.abs(np.mean(theta) / (3.0 * math.sqrt(math.pi / 2)) - 1) < 0.06  # Rayleigh
    for d in ex[:20]:
        assert np.allclose(d.points, SYM_P, atol=1e-12)            # tilt alone: same points
        assert np.allclose(d.frames[:, 0], -d.approach, atol=1e-12)
        assert np.allclose(d.frames @ d.frames.transpose(0, 2, 1), np.eye(3), atol=1e-12)
        assert np.allclose(np.linalg.det(d.frames), 1.0)
    # pose: one rigid translation for all four tips (the faces' tangential parts of it)
    ex = draws(execution_noise_pose_m=0.001)
    off = np.stack([d.offset_m for d in ex])
    assert np.allclose(off[:, 0, 1:], off[:, 1, 1:], atol=1e-12)       # both x faces
    assert np.allclose(off[:, 0, 2], off[:, 2, 2], atol=1e-12)         # x and y faces: z
    assert np.abs(np.sqrt(np.mean(off[:, 0, 1:] ** 2)) / 0.001 - 1) < 0.1  # 400 values


def test_rotation_matrix_is_rodrigues():
    assert np.array_equal(rotation_matrix(np.zeros(3)), np.eye(3))
    r = rotation_matrix([0.0, 0.0, math.pi / 2])
    assert np.allclose(r @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)
    w = np.array([0.3, -0.2, 0.5])
    assert np.allclose(rotation_matrix(w) @ w, w) and np.allclose(rotation_matrix(-w),
                                                                  rotation_matrix(w).T)


def test_face_centre_grasp_keeps_holding_where_a_near_edge_grasp_misses(box, planes):
    gs = _grasps((SYM_P, SYM_N), (EDGE_P, EDGE_N))
    k = 8
    cfg = ShakeConfig.of(**FAST, **SMALL, executions=k, seed=1)
    tr = shake_grasps(box, gs, SceneConfig(), cfg)
    dist = tr[~tr.control]
    held = dist.groupby(["grasp_id", "execution"]).held.all()
    sym, edge = (held.xs(int(g), level="grasp_id") for g in gs.grasp_ids)
    assert sym.all() and len(sym) == k
    # A near-edge tip pushed past the edge lands on the top face (its normal turns 90°):
    # those executions, and only those, lose the grasp (here at the settle: its own
    # outcome, not "not held").
    key = int(gs.grasp_ids[1])
    off_face = np.array([np.abs(draw_execution(EDGE_P, EDGE_N, box.center_mass, cfg, planes,
                                               key, e).normals - EDGE_N).max() > 0.5
                         for e in range(k)])
    assert 0 < off_face.sum() < k
    assert np.array_equal(edge.to_numpy(), ~off_face)
    lost = dist[(dist.grasp_id == key) & dist.execution.isin(np.flatnonzero(off_face))]
    assert (lost.status == "settle_failed").all() and not lost.settled.any()
