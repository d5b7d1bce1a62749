"""grasp-harness: do analytic four-fingertip grasps really hold? Plan, score, shake in MuJoCo.

The public API is flat (``harness.load_object("box")``); names load lazily so that
``import harness`` and ``harness --help`` stay fast.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    # errors
    "HarnessError": "harness.errors", "MeshError": "harness.errors",
    "UnknownObjectError": "harness.errors", "GraspFileError": "harness.errors",
    "ConfigError": "harness.errors", "PlannerError": "harness.errors",
    "SimulationError": "harness.errors",
    # objects and grasps
    "load_object": "harness.objects", "ObjectModel": "harness.objects",
    "SurfaceSamples": "harness.objects", "BUILTINS": "harness.objects",
    "mesh_from_arrays": "harness.objects",
    "GraspSet": "harness.grasps", "read_grasps": "harness.grasps",
    "write_grasps": "harness.grasps",
    # analytic metrics
    "cone_edges": "harness.friction", "primitive_wrenches": "harness.wrench",
    "score_grasps": "harness.metrics", "GraspScores": "harness.metrics",
    "force_closure": "harness.metrics", "epsilon_l1": "harness.metrics",
    "epsilon_linf": "harness.metrics", "gws_volume": "harness.metrics",
    "epsilon_l1_exact": "harness.metrics", "score_grasp_set": "harness.metrics",
    # planners and the medial axis
    "plan_grasps": "harness.planners", "STRATEGIES": "harness.planners",
    "medial_axis": "harness.medial", "MedialAxis": "harness.medial",
    # physics
    "decompose": "harness.decomposition", "CoacdParams": "harness.decomposition",
    "ConvexDecomposition": "harness.decomposition",
    "build_scene": "harness.scene", "export_scene": "harness.scene",
    "build_spec": "harness.scene", "SceneInfo": "harness.scene",
    "ShakeConfig": "harness.shake", "shake_grasps": "harness.shake",
    "settle_grasp": "harness.shake", "grip_forces": "harness.shake",
    "disturbance_directions": "harness.shake", "TRIAL_COLUMNS": "harness.shake",
    # sweeps and reports
    "load_config": "harness.config", "ExperimentConfig": "harness.config",
    "config_from_dict": "harness.config", "to_toml": "harness.config",
    "run_sweep": "harness.sweep", "enumerate_tasks": "harness.sweep", "Task": "harness.sweep",
    "SweepResult": "harness.sweep",
    "write_report": "harness.report", "compute_numbers": "harness.report",
    "auc": "harness.report", "roc_curve": "harness.report",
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
