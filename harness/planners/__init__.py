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

# Keywords of the old call form plan_grasps(obj, samples, strategy, mu, rng, **kw), kept
# until every caller passes a PlanConfig; they map one-to-one onto PlanConfig fields.
_LEGACY_KEYWORDS = ("time_limit_s", "max_grasps", "max_iterations", "prefilter",
                    "cone_edges", "max_members", "angle_margin", "span_margin",
                    "grasps_per_point", "test_batch", "enumerate_limit", "medial_retries",
                    "grasp_selection")


def plan_grasps(obj: ObjectModel, samples: SurfaceSamples, config: PlanConfig | str,
                rng: np.random.Generator | float, *legacy_rng: np.random.Generator,
                seed: int | None = None, **legacy) -> GraspSet:
    """Plan four-contact grasps on ``obj`` (an ObjectModel) from its ``samples``.

    config: a PlanConfig (strategy, mu, budgets, planner options). rng: the Generator
    every random choice comes from. seed: only recorded in the GraspSet (provenance).
    Returns a GraspSet (possibly empty) with counters in ``stats`` (planner.py).

    The old form ``plan_grasps(obj, samples, strategy, mu, rng, time_limit_s=...,
    max_grasps=..., max_iterations=..., prefilter=..., cone_edges=..., seed=...,
    max_members=..., ...)`` still works: it builds the same PlanConfig (old
    ``max_members = 0`` meant no cap, as None does now).
    """
    if isinstance(config, str):
        if len(legacy_rng) != 1:
            raise TypeError("plan_grasps(obj, samples, strategy, mu, rng, ...): give the rng "
                            "(or pass a PlanConfig: plan_grasps(obj, samples, config, rng))")
        unknown = sorted(set(legacy) - set(_LEGACY_KEYWORDS))
        if unknown:
            from harness.core.errors import PlannerError
            raise PlannerError(f"unknown option(s) {', '.join(unknown)}; valid: "
                               f"{', '.join(_LEGACY_KEYWORDS)}")
        if legacy.get("max_members") == 0:
            legacy["max_members"] = None
        if legacy.get("max_grasps") == 0:
            legacy["max_grasps"] = None
        mu = rng
        config = PlanConfig(strategy=config, mu=float(mu), **legacy)
        rng = legacy_rng[0]
    elif legacy_rng or legacy:
        raise TypeError("plan_grasps(obj, samples, config, rng, seed=None): the other "
                        "settings belong in the PlanConfig (config.replace(...))")
    if not isinstance(config, PlanConfig):
        raise TypeError(f"config must be a PlanConfig, got {type(config).__name__}")
    return get_planner(config).plan(obj, samples, rng, seed=seed)
