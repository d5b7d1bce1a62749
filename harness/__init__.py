"""grasp-harness: do analytic four-fingertip grasps really hold? Plan, score, shake in MuJoCo.

The public API is flat (``harness.load_object("box")``); names load lazily so that
``import harness`` and ``harness --help`` stay fast.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    # errors
    "HarnessError": "harness.core.errors", "MeshError": "harness.core.errors",
    "UnknownObjectError": "harness.core.errors", "GraspFileError": "harness.core.errors",
    "ConfigError": "harness.core.errors", "PlannerError": "harness.core.errors",
    "SimulationError": "harness.core.errors",
    # objects, shipped models and grasps
    "load_object": "harness.geometry.loading", "ObjectModel": "harness.geometry.objects",
    "SurfaceSamples": "harness.geometry.objects", "BUILTINS": "harness.geometry.primitives",
    "mesh_from_arrays": "harness.geometry.loading",
    "model_names": "harness.geometry.models", "load_manifest": "harness.geometry.models",
    "GraspSet": "harness.core.grasps", "read_grasps": "harness.core.grasps",
    "write_grasps": "harness.core.grasps",
    # analytic metrics and capacity
    "cone_edges": "harness.analytic.friction", "primitive_wrenches": "harness.analytic.wrench",
    "ScoreConfig": "harness.analytic.metrics",
    "score_grasps": "harness.analytic.metrics", "GraspScores": "harness.analytic.metrics",
    "force_closure": "harness.analytic.metrics", "epsilon_l1": "harness.analytic.metrics",
    "epsilon_linf": "harness.analytic.metrics", "gws_volume": "harness.analytic.metrics",
    "score_grasp_set": "harness.analytic.metrics",
    "direction_capacity": "harness.analytic.capacity", "grip_forces": "harness.analytic.grip",
    # planners, the medial axis and the common grasp
    "PlanConfig": "harness.planners", "plan_grasps": "harness.planners",
    "STRATEGIES": "harness.planners",
    "medial_axis": "harness.geometry.medial", "MedialAxis": "harness.geometry.medial",
    "CommonGraspConfig": "harness.planners.common_grasp",
    "find_common_grasps": "harness.planners.common_grasp",
    # physics
    "decompose": "harness.geometry.decomposition", "CoacdParams": "harness.geometry.decomposition",
    "ConvexDecomposition": "harness.geometry.convex_parts",
    "SceneConfig": "harness.sim.scene", "build_scene": "harness.sim.scene",
    "export_scene": "harness.sim.scene", "build_spec": "harness.sim.scene",
    "SceneInfo": "harness.sim.scene", "HandConfig": "harness.sim.hand",
    "ShakeConfig": "harness.sim.protocol", "shake_grasps": "harness.sim.shake",
    "settle_grasp": "harness.sim.shake", "TRIAL_COLUMNS": "harness.sim.shake",
    "disturbance_directions": "harness.sim.disturbances",
    # articulated hands: the registry, a TOML spec, reach (docs/hands.md)
    "get_hand": "harness.sim.hands", "load_hand_spec": "harness.sim.hands",
    "ReachConfig": "harness.sim.reach", "reach_grasps": "harness.sim.reach",
    # experiments: one task, sweeps, reports
    "Task": "harness.experiment.tasks", "run_task": "harness.experiment.pipeline",
    "load_config": "harness.experiment.config", "ExperimentConfig": "harness.experiment.config",
    "config_from_dict": "harness.experiment.config", "to_toml": "harness.experiment.config",
    "run_sweep": "harness.experiment.sweep", "enumerate_tasks": "harness.experiment.tasks",
    "SweepResult": "harness.experiment.sweep",
    "write_report": "harness.report", "compute_numbers": "harness.report",
    "auc": "harness.core.stats", "roc_curve": "harness.core.stats",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'harness' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
