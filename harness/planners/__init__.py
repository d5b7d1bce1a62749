"""Grasp planners: the concurrent-grasp planner (Watcharawisetkul) and Random4SP (Borst 2003).

``plan_grasps(obj, samples, config, rng)`` is the entry point, with every setting in a
:class:`PlanConfig` (config.py, the only holder of planner defaults); one file per
member (concurrent.py: uniform, near_cm, medial_point; random4sp.py: random4sp and the
unfiltered "random" control), a base class and a registry in planner.py.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

# Members register themselves on import (one file per member); the package imports them
# so that the registry is complete whenever any planner module is used.
from harness.planners import concurrent, random4sp  # noqa: F401
from harness.planners.config import PlanConfig, PlanConfigError
from harness.planners.planner import (
    STOP_GRASPS,
    STOP_ITERATIONS,
    STOP_TIME,
    Planner,
    get_planner,
    register_planner,
)
from harness.planners.strategies import CONCURRENT_STRATEGIES, CONTROLS, STRATEGIES

if TYPE_CHECKING:
    from harness.core.grasps import GraspSet
    from harness.geometry.objects import ObjectModel, SurfaceSamples

__all__ = ["STRATEGIES", "CONCURRENT_STRATEGIES", "CONTROLS", "PlanConfig", "PlanConfigError",
           "Planner", "get_planner", "register_planner", "plan_grasps", "STOP_TIME",
           "STOP_GRASPS", "STOP_ITERATIONS"]

def plan_grasps(obj: ObjectModel, samples: SurfaceSamples, config: PlanConfig,
                rng: np.random.Generator, *, seed: int | None = None) -> GraspSet:
    """Plan four-contact grasps on ``obj`` (an ObjectModel) from its ``samples``.

    config: a PlanConfig (strategy, mu, budgets, planner options). rng: the Generator
    every random choice comes from. seed: only recorded in the GraspSet (provenance).
    Returns a GraspSet (possibly empty) with counters in ``stats`` (planner.py).
    """
    if not isinstance(config, PlanConfig):
        raise TypeError(f"plan_grasps(obj, samples, config, rng): config must be a "
                        f"PlanConfig (PlanConfig(strategy=..., mu=..., ...)), got "
                        f"{type(config).__name__}")
    return get_planner(config).plan(obj, samples, rng, seed=seed)
