"""CommonGraspConfig: every setting of the common-grasp search and its default, in one place.

`harness common-grasp` takes its flags from these fields (``--distance-tol`` is
``distance_tol``), an experiment's ``[common_grasp]`` section its keys (``mu`` and
``seed`` there come from ``[friction]`` and ``[sweep]``), and the search and its runner
(:func:`harness.planners.common_grasp.find_common_grasps`,
:func:`harness.experiment.common_grasp.run_common_grasp`) read them. The defaults follow
Sintov et al. 2013 (OCOG; docs/common_grasp.md cites it in full): contact distances within
+-5 %, normals within the friction cone, Q0 = 0.1.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from harness.core import defaults, validate
from harness.core.errors import ConfigError
from harness.core.params import check, param
from harness.planners.strategies import CONCURRENT_STRATEGIES

MAX_PLAN_TIME_S = 86_400.0  # one day: a longer per-object budget is a typo


@dataclass(frozen=True)
class CommonGraspConfig:
    """The common-grasp search: candidate sets, tolerances, validation.

    Attributes:
        objects: two or more built-ins, models or mesh paths of one scale; () in an
            experiment's section means its ``[objects]`` names.
        strategy: the concurrent planner's strategy for every object's candidate set.
        mu: Coulomb coefficient of the planning, the scoring and the simulation.
        q_min: Q0, the least eps_l1 of a feasible grasp.
        distance_tol: relative tolerance on each of the six contact distances
            (0.05 = +-5 %).
        angle_tol_deg: tolerance on each normal-edge angle, deg; 0 means the friction
            cone's half-angle atan(mu) (the paper's "normals inside a friction cone").
        max_configs: at most this many common configurations in the ranking.
        samples: surface samples per object.
        grasps_per_object: planned grasps kept per object (a uniform "spread" subset of
            all the planner found within its budget): the size of each candidate set.
        plan_time_s: the planner's budget per object, s.
        plan_times_s: per-object budgets, s, as (name, seconds) pairs overriding
            plan_time_s (an object whose planner finds fewer grasps per second can be
            given longer).
        iterations: the deterministic budget, concurrent points per object; 0 = the time
            budget alone (not repeatable); with it the time is only a safety cap.
        max_members: cone members per concurrent point (0 = no cap): a cap spreads the
            budget over more concurrent points, so the sets hold more diverse shapes.
        configs: configurations (best first) posed, shaken and drawn.
        best_sample: each object's best grasp (the "best per-object" comparison) is the
            best of the grasps already scored and this many more drawn uniformly.
        shake: shake the posed configurations and the best per-object grasps in MuJoCo.
        pictures: draw one PNG per posed configuration.
        seed: the root of every random stream (SeedSequence, spawn key = object name).
        grasp_sweep: (``harness run`` only) also run the config's grasp sweep; an
            experiment's section defaults it to whether the config has a ``[planner]``.
    """

    SECTION = "common_grasp"
    objects: tuple[str, ...] = param((), "two or more objects of one scale ([] in a config: "
                                     "its [objects] names)", allowed="two or more names")
    strategy: str = param("uniform", "concurrent-point strategy of the planner",
                          choices=CONCURRENT_STRATEGIES)
    mu: float = param(defaults.MU, "Coulomb friction of the planning, scoring and "
                      "simulation", lo=0.0, hi=10.0, lo_open=True)
    q_min: float = param(0.1, "least eps_l1 of a feasible grasp (Q0)", lo=0.0, hi=1.0)
    distance_tol: float = param(0.05, "relative tolerance on the six contact distances",
                                lo=0.0, hi=0.5, lo_open=True)
    angle_tol_deg: float = param(0.0, "tolerance on the normal-edge angles (0 = atan(mu))",
                                 unit="deg", lo=0.0, hi=90.0)
    max_configs: int = param(20, "at most this many common configurations listed", lo=1)
    samples: int = param(800, "surface samples per object", lo=4)
    grasps_per_object: int = param(100_000, "planned grasps kept per object", lo=4)
    plan_time_s: float = param(3.0, "planner budget per object", unit="s", lo=0.0,
                               hi=MAX_PLAN_TIME_S, lo_open=True)
    plan_times_s: tuple[tuple[str, float], ...] = param(
        (), "per-object budgets overriding plan_time_s", unit="s",
        allowed="a table {object = seconds}")
    iterations: int = param(0, "deterministic planner budget: concurrent points per object "
                            "(0 = the time budget alone, not repeatable; with it the time "
                            "is only a cap)", lo=0)
    max_members: int = param(32, "cone members per concurrent point (0 = no cap)",
                             allowed="0 or an integer >= 4")
    configs: int = param(3, "configurations posed, shaken and drawn", lo=1, hi=1000)
    best_sample: int = param(2000, "each object's best grasp: the best of the matched ones "
                             "and this many more drawn uniformly", lo=1)
    shake: bool = param(True, "shake the posed configurations in MuJoCo")
    pictures: bool = param(True, "draw one PNG per posed configuration")
    seed: int = param(0, "the root of every random stream", lo=0)
    grasp_sweep: bool = param(True, "(harness run only) also run the config's grasp sweep")

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        if len(set(self.objects)) != len(self.objects):
            raise ConfigError(f"objects: duplicate entries in {list(self.objects)}")
        if len(self.objects) == 1:
            raise ConfigError(f"objects = {list(self.objects)} is out of range; allowed "
                              "two or more objects, or [] for the [objects] names")
        check(self)
        for name, t in self.plan_times_s:
            if isinstance(t, bool) or not isinstance(t, int | float) \
                    or not 0 < t <= MAX_PLAN_TIME_S:
                raise ConfigError(f"plan_times_s.{name} = {t!r} is out of range; allowed a "
                                  f"number of seconds in (0, {MAX_PLAN_TIME_S:g}]")
        if self.max_members != 0:
            validate.integer(self, "max_members", 4)  # 0 = no cap

    @property
    def angle_tol_rad(self) -> float:
        """The normal-angle tolerance, rad (atan(mu) when angle_tol_deg is 0)."""
        if self.angle_tol_deg > 0:
            return math.radians(self.angle_tol_deg)
        return math.atan(self.mu)

    def plan_time_for(self, name: str) -> float:
        """The planner's budget for object ``name`` (its plan_times_s entry, else
        plan_time_s), s."""
        return float(dict(self.plan_times_s).get(name, self.plan_time_s))

    def plan_config(self, cone_edges: int | None = None):
        """The PlanConfig of every object's candidate set (cone_edges: None = its default).

        surface="mesh": the configurations are posed and snapped onto each object's mesh,
        so its grasps are planned on the same surface.
        """
        from harness.planners.config import PlanConfig
        extra = {} if cone_edges is None else {"cone_edges": int(cone_edges)}
        return PlanConfig(strategy=self.strategy, mu=self.mu, surface="mesh",
                          samples=self.samples, time_limit_s=self.plan_time_s,
                          max_iterations=self.iterations or None,
                          max_members=self.max_members or None, **extra)

    def replace(self, **changes) -> CommonGraspConfig:
        return dataclasses.replace(self, **changes)
