"""PlanConfig: every planner setting and its default, in one frozen, validated dataclass.

This is the only place planner defaults live (docs/planners.md explains each one); the
CLI (``harness plan``), the sweep and the benchmarks build a PlanConfig and pass it whole
to :func:`harness.planners.plan_grasps`.

Watcharawisetkul states its friction as a 10 deg half-angle (``mu = tan 10 deg = 0.176``); the
default here is Borst's ``mu = 0.5``, the harness-wide default (``harness plan
--half-angle 10`` reproduces Watcharawisetkul's setting).
"""

import dataclasses
import math
from dataclasses import dataclass

from harness.core import defaults, validate
from harness.core.errors import ConfigError, PlannerError
from harness.planners.strategies import CONCURRENT_STRATEGIES, REGISTRY

GRASP_SELECTIONS = ("spread", "first")
# Where surface samples are drawn: the object's mesh, or the boundary of the union of its
# convex collision parts (CoACD; harness.geometry.collision), what the simulation touches.
SURFACES = ("mesh", "collision")
# surface = None (the default) resolves to this, or to "mesh" for sample_method "facets"
# (Watcharawisetkul's facet centres are a mesh's: a union of hulls has no faces to decimate).
DEFAULT_SURFACE = "collision"

# One concurrent point whose members have more 4-subsets than this is not enumerated but
# sampled: this many 4-subsets drawn uniformly (an unbiased sample of its positively
# spanning subsets, stats "points_sampled" / "spanning_estimate"). Chosen so that one
# point costs less than Watcharawisetkul's 0.5 s budget at the chunked enumeration's rate
# (docs/planners.md, "No member cap"): a run always reaches more than one point's worth.
ENUMERATE_LIMIT = 2_000_000

# `harness plan`'s defaults for the flags it is not given (harness/cli/plan.py applies
# them; docs/planners.md). A person at a terminal wants a bounded, repeatable answer in
# seconds, spread over many concurrent points; PlanConfig's own defaults below are seed
# 000's 0.5 s of everything, which on the l_shape wrote 48,905 grasps (21 MB) from one
# concurrent point. Sweeps set their budgets in the TOML (experiments/*.toml) and keep
# PlanConfig's defaults, so these change no sweep.
CLI_MAX_ITERATIONS = 16        # concurrent points (uniform, near_cm, medial_point)
CLI_RANDOM_ITERATIONS = 2000   # random 4-contact candidates (random4sp, random)
CLI_MAX_GRASPS = 500           # grasps written; with no budget flag given, each point
                               # keeps CLI_MAX_GRASPS / CLI_MAX_ITERATIONS (32) of its own
CLI_TIME_LIMIT_S = 60.0        # safety cap, s, under an iteration budget


class PlanConfigError(ConfigError, PlannerError):
    """A planner setting that is unknown or out of range (both a ConfigError, as every
    stage config raises, and a PlannerError, as the planners always raised)."""


@dataclass(frozen=True)
class PlanConfig:
    """Settings of one planner run (units in the names; validated when built).

    strategy:       "uniform" | "near_cm" | "medial_point" (Watcharawisetkul's concurrent planner),
                    "random4sp" (Borst 2003) or "random" (unfiltered control).
    mu:             Coulomb friction coefficient, > 0 (half-angle atan(mu) < 90 deg).
    cone_edges:     m of the metrics' inscribed polygonal cone every grasp must satisfy.
    samples:        surface samples the caller draws (ObjectModel.surface_samples).
    sample_method:  "even" (farthest-point, the default), "facets" (Watcharawisetkul's facet
                    centres of a decimated mesh) or "random" (area-weighted).
    surface:        "collision" (sample the boundary of the union of the CoACD parts, the
                    geometry the simulation touches: on scans CoACD inflates 1-3 mm and
                    bridges concavities, and mesh contacts become geometry mismatches;
                    docs/planners.md) or "mesh" (sample the object's mesh). None (the
                    default) resolves when built: "collision", or "mesh" when
                    sample_method is "facets" (a union of hulls has no facets to
                    decimate); the built config always holds "mesh" or "collision".
                    "collision" with "facets" given explicitly is refused. Mass
                    properties (centre of mass, rho) stay the mesh's.
    time_limit_s:   wall-clock budget, s; with max_iterations it is only a safety cap
                    (stats "stopped_by" = "time_limit" records that it fired). None = no
                    wall-clock limit (needs max_iterations: the budget is then
                    deterministic alone; a sweep's default).
    max_iterations: deterministic budget: concurrent points / random candidates; None =
                    time limit only (Watcharawisetkul's protocol, not repeatable).
    max_grasps:     return at most this many grasps; None = all found.
    grasp_selection: "spread": concurrent planners return a uniform random subset of all
                    grasps found within the budget (reservoir sampling, so a small
                    max_grasps covers many concurrent points); "first": the first N in
                    generation order, stopping as soon as N are found. Random4SP's
                    candidates are i.i.d., so its first N already are a uniform sample.
    prefilter:      Borst's pre-filter (random4sp).
    max_members:    cap on cone members per concurrent point (a random subset); None = no
                    cap (Watcharawisetkul enumerates every member).
    grasps_per_point: keep a uniform random K of each concurrent point's grasps; None = all.
    enumerate_limit: a point with more member 4-subsets is sampled (this many uniform
                    draws) instead of enumerated; see ENUMERATE_LIMIT.
    medial_retries: medial_point: a medial centre that yields no grasp is replaced by
                    another one up to this many times per iteration (not counted as
                    iterations; stats "centres_tried" / "centres_used").
    angle_margin:   relative shrink of the effective friction coefficient (strictness).
    span_margin:    minimum normalised positive-span weight of a 4-subset.
    test_batch:     random4sp: candidates per full force-closure test call.
    """

    strategy: str = "uniform"
    mu: float = defaults.MU
    cone_edges: int = defaults.CONE_EDGES
    samples: int = 800
    sample_method: str = "even"
    surface: str | None = None
    time_limit_s: float | None = 0.5
    max_iterations: int | None = None
    max_grasps: int | None = None
    grasp_selection: str = "spread"
    prefilter: bool = True
    max_members: int | None = None
    grasps_per_point: int | None = None
    enumerate_limit: int = ENUMERATE_LIMIT
    medial_retries: int = 8
    angle_margin: float = 0.01
    span_margin: float = 1e-3
    test_batch: int = 64

    def __post_init__(self) -> None:
        from harness.geometry.sampling import SAMPLE_METHODS
        valid = tuple(REGISTRY)  # the live registry (a planner added at run time counts)
        if self.strategy not in valid:
            raise PlanConfigError(f"strategy = {self.strategy!r} is unknown; "
                                  f"{validate.suggest(str(self.strategy), valid)}valid: "
                                  f"{', '.join(valid)}")
        if self.sample_method not in SAMPLE_METHODS:
            raise PlanConfigError(f"sample_method = {self.sample_method!r} is unknown; "
                                  f"{validate.suggest(str(self.sample_method), SAMPLE_METHODS)}"
                                  f"valid: {', '.join(SAMPLE_METHODS)}")
        # Not a field (so neither in TOML nor in eq): whether surface was left to resolve,
        # so that replace(sample_method=...) resolves it again.
        object.__setattr__(self, "_surface_auto", self.surface is None)
        if self.surface is None:
            object.__setattr__(self, "surface", "mesh" if self.sample_method == "facets"
                               else DEFAULT_SURFACE)
        if self.surface not in SURFACES:
            raise PlanConfigError(f"surface = {self.surface!r} is unknown; "
                                  f"{validate.suggest(str(self.surface), SURFACES)}valid: "
                                  f"{', '.join(SURFACES)}")
        if self.surface == "collision" and self.sample_method == "facets":
            raise PlanConfigError("sample_method = 'facets' is not available with surface = "
                                  "'collision' (the parts' union has no facets to decimate); "
                                  "use surface = 'mesh' (the default with facets) or "
                                  "sample_method 'even' or 'random'")
        if self.grasp_selection not in GRASP_SELECTIONS:
            raise PlanConfigError(f"grasp_selection = {self.grasp_selection!r} is unknown; "
                                  f"valid: {', '.join(GRASP_SELECTIONS)}")
        mu = self.mu
        if not (isinstance(mu, (int, float)) and math.isfinite(mu) and mu > 0):
            raise PlanConfigError(f"mu = {mu} is out of range; allowed (0, inf), finite "
                                  "(frictionless four-finger grasps cannot be force closure "
                                  "in 3D; mu = 0.176 is a 10 deg half-angle, 0.5 Borst's)")
        if self.time_limit_s is not None and not (
                isinstance(self.time_limit_s, (int, float)) and not isinstance(
                    self.time_limit_s, bool) and math.isfinite(self.time_limit_s)
                and self.time_limit_s > 0):
            raise PlanConfigError(f"time_limit_s = {self.time_limit_s} is out of range; "
                                  "allowed (0, inf) seconds (Watcharawisetkul: 0.5)")
        self._int("cone_edges", 3)
        self._int("samples", 4)
        self._int("enumerate_limit", 1)
        self._int("medial_retries", 0)
        self._int("test_batch", 1)
        for name, lo in (("max_iterations", 1), ("max_grasps", 1), ("max_members", 4),
                         ("grasps_per_point", 1)):
            self._int(name, lo, optional=True)
        if not isinstance(self.prefilter, bool):
            raise PlanConfigError(f"prefilter = {self.prefilter!r} must be true or false")
        if not (isinstance(self.angle_margin, (int, float)) and 0 <= self.angle_margin < 1):
            raise PlanConfigError(f"angle_margin = {self.angle_margin} is out of range; "
                                  "allowed [0, 1)")
        if not (isinstance(self.span_margin, (int, float)) and 0 <= self.span_margin < 0.25):
            raise PlanConfigError(f"span_margin = {self.span_margin} is out of range; "
                                  "allowed [0, 0.25)")

    def _int(self, name: str, lo: int, optional: bool = False) -> None:
        validate.integer(self, name, lo, optional=optional, error=PlanConfigError)

    @property
    def concurrent(self) -> bool:
        """True for Watcharawisetkul's concurrent planner (uniform, near_cm, medial_point)."""
        return self.strategy in CONCURRENT_STRATEGIES

    def replace(self, **changes) -> "PlanConfig":
        """A copy with ``changes`` (validated again); unknown names are refused."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            hint = validate.suggest(unknown[0], tuple(sorted(names)))
            raise PlanConfigError(f"{', '.join(unknown)}: unknown PlanConfig field(s); "
                                  f"{hint}valid: {', '.join(sorted(names))}")
        if getattr(self, "_surface_auto", False) and "surface" not in changes:
            changes["surface"] = None  # resolved again (facets -> mesh)
        return dataclasses.replace(self, **changes)

    def surface_samples(self, obj, seed: int, decomposition=None, clearance_m: float = 0.0):
        """``obj``'s oriented surface samples for this config (samples, sample_method,
        surface): a SurfaceSamples, object frame, metres, outward unit normals.

        surface = "collision" samples the boundary of the union of ``decomposition``'s
        convex parts (a ConvexDecomposition; None = ``decompose(obj)`` at the default
        CoacdParams, cached / shipped), keeping the points a fingertip sphere of radius
        ``clearance_m`` touches without entering another part (the pipeline passes the
        scene's fingertip radius; harness.geometry.collision.CollisionSurface.on_boundary).
        """
        if self.surface == "mesh":
            return obj.surface_samples(self.samples, self.sample_method, seed=seed)
        from harness.geometry.collision import collision_surface_samples
        from harness.geometry.objects import SurfaceSamples
        if decomposition is None:
            from harness.geometry.decomposition import decompose
            decomposition = decompose(obj)
        return SurfaceSamples(*collision_surface_samples(
            decomposition.parts, self.samples, self.sample_method, seed=seed,
            clearance_m=clearance_m))


def default_of(name: str):
    """The dataclass default of a PlanConfig field (for CLI help texts)."""
    return {f.name: f.default for f in dataclasses.fields(PlanConfig)}[name]
