"""PlanConfig: every planner setting and its default, in one frozen, validated dataclass.

This is the only place planner defaults live (docs/planners.md explains each one); the
CLI (``harness plan``), the sweep and the benchmarks build a PlanConfig and pass it whole
to :func:`harness.planners.plan_grasps`.

Watcharawisetkul states its friction as a 10 deg half-angle (``mu = tan 10 deg = 0.176``); the
default here is Borst's ``mu = 0.5``, the harness-wide default (``harness plan
--half-angle 10`` reproduces Watcharawisetkul's setting).
"""

import dataclasses
from dataclasses import dataclass

from harness.core import defaults, validate
from harness.core.errors import ConfigError, PlannerError
from harness.core.params import INTEGER, check, declared, param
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

# enough_grasps of the shipped sweeps and `harness evaluate`: this many times keep_grasps
# distinct FC candidates (docs/planners.md, "Stop when enough"). The kept subset is then
# a uniform 1 in 4 of the candidates, so the grasps shaken still depend on the keep
# stream, and a quarter of the candidates could be lost to the tolerance without
# keep_grasps running short.
ENOUGH_MULTIPLE = 4


class PlanConfigError(ConfigError, PlannerError):
    """A planner setting that is unknown or out of range (both a ConfigError, as every
    stage config raises, and a PlannerError, as the planners always raised)."""


def _strategies() -> tuple[str, ...]:
    return tuple(REGISTRY)  # the live registry (a planner added at run time counts)


def _sample_methods() -> tuple[str, ...]:
    from harness.geometry.sampling import SAMPLE_METHODS
    return SAMPLE_METHODS


@dataclass(frozen=True)
class PlanConfig:
    """Settings of one planner run, validated when built. Each field is declared once
    (harness.core.params: default, unit, allowed values, one line of help); the TOML's
    [planner] keys, `harness plan`'s flags and docs/planners.md's reference table read the
    declaration, and docs/planners.md gives the reasons. Beyond the one-liners:

    surface:        None resolves when built: "collision", or "mesh" when sample_method is
                    "facets" (a union of hulls has no facets to decimate); the built config
                    holds "mesh" or "collision", and "collision" with "facets" given
                    explicitly is refused. Mass properties (centre of mass, rho) stay the
                    mesh's. "collision" samples what the simulation touches: on scans CoACD
                    inflates 1-3 mm and bridges concavities, and mesh contacts become
                    geometry mismatches.
    time_limit_s:   with max_iterations only a safety cap (stats "stopped_by" =
                    "time_limit" records that it fired); None needs max_iterations (the
                    budget is then deterministic alone; a sweep's default).
    max_iterations: None = the time limit alone (Watcharawisetkul's protocol, not
                    repeatable).
    grasp_selection: "spread" is reservoir sampling (a small max_grasps covers many
                    concurrent points); "first" stops as soon as N are found. Random4SP's
                    candidates are i.i.d., so its first N already are a uniform sample.
    medial_retries: replacements are not counted as iterations (stats "centres_tried" /
                    "centres_used").
    enough_grasps:  a deterministic budget (no clock): the run ends on the grasp that
                    makes this many distinct grasps (harness.planners.diversity, in the
                    order found; FC ones, except the unfiltered random control, whose
                    candidates are not tested), stats "stopped_by" = "enough_grasps". The
                    concurrent planner then draws each point's share (the missing number
                    over the points left of max_iterations, as grasps_per_point does)
                    instead of enumerating it. A sweep sets ENOUGH_MULTIPLE x keep_grasps.
    """

    SECTION = "planner"
    strategy: str = param("uniform", "concurrent points (uniform, near_cm, medial_point), "
                          "Borst's random4sp, or the unfiltered random control",
                          choices=_strategies)
    mu: float = param(defaults.MU, "Coulomb friction coefficient (0.176: a 10 deg "
                      "half-angle; frictionless grasps cannot be force closure in 3D)",
                      lo=0.0, lo_open=True)
    cone_edges: int = param(defaults.CONE_EDGES, "edges m of the metrics' inscribed "
                            "polygonal cone every grasp must satisfy", lo=3)
    samples: int = param(800, "surface samples drawn", lo=4)
    sample_method: str = param("even", "even (farthest-point), facets (Watcharawisetkul's "
                               "facet centres) or random (area-weighted)",
                               choices=_sample_methods)
    surface: str | None = param(None, "sample the collision surface (the CoACD parts' "
                                "union, what the simulation touches) or the mesh; none: "
                                "collision, or mesh with sample_method facets",
                                choices=SURFACES, optional=True)
    time_limit_s: float | None = param(0.5, "wall-clock budget, a safety cap with "
                                       "max_iterations; none: no clock (needs "
                                       "max_iterations)", unit="s", lo=0.0, lo_open=True,
                                       optional=True, flag="--time-limit")
    max_iterations: int | None = param(None, "deterministic budget: concurrent points / "
                                       "random candidates; none: the time limit alone",
                                       kind=INTEGER, lo=1, optional=True)
    max_grasps: int | None = param(None, "return at most this many grasps; none: all found",
                                   kind=INTEGER, lo=1, optional=True)
    grasp_selection: str = param("spread", "with max_grasps: a uniform random N of all "
                                 "grasps found (spread) or the first N (first)",
                                 choices=GRASP_SELECTIONS)
    enough_grasps: int | None = param(None, "stop once this many distinct FC grasps are "
                                      "found (harness.planners.diversity; shipped sweeps: "
                                      "4 x keep_grasps); concurrent: each point's share "
                                      "drawn, not enumerated; none: no such stop",
                                      kind=INTEGER, lo=1, optional=True)
    prefilter: bool = param(True, "random4sp: Borst's pre-filter")
    max_members: int | None = param(None, "concurrent: cap on cone members per point (a "
                                    "random subset); none: no cap (Watcharawisetkul)",
                                    kind=INTEGER, lo=4, optional=True)
    grasps_per_point: int | None = param(None, "concurrent: keep a uniform random K of "
                                         "each point's grasps; none: all", kind=INTEGER,
                                         lo=1, optional=True)
    enumerate_limit: int = param(ENUMERATE_LIMIT, "concurrent: a point with more member "
                                 "4-subsets is sampled (this many draws), not enumerated",
                                 lo=1)
    medial_retries: int = param(8, "medial_point: replacements per iteration for a centre "
                                "that yields no grasp", lo=0)
    angle_margin: float = param(0.01, "relative shrink of the effective friction "
                                "coefficient (strictness)", lo=0.0, hi=1.0, hi_open=True)
    span_margin: float = param(1e-3, "minimum normalised positive-span weight of a "
                               "4-subset", lo=0.0, hi=0.25, hi_open=True)
    test_batch: int = param(64, "random4sp: candidates per full force-closure test call",
                            lo=1)

    def __post_init__(self) -> None:
        # The names first, with the planner's messages ("valid: ..."; check()'s CHOICE
        # test then passes), then every declared range.
        for name in ("strategy", "sample_method", "surface", "grasp_selection"):
            self._known(name)
        check(self, error=PlanConfigError)
        # Not a field (so neither in TOML nor in eq): whether surface was left to resolve,
        # so that replace(sample_method=...) resolves it again.
        object.__setattr__(self, "_surface_auto", self.surface is None)
        if self.surface is None:
            object.__setattr__(self, "surface", "mesh" if self.sample_method == "facets"
                               else DEFAULT_SURFACE)
        if self.surface == "collision" and self.sample_method == "facets":
            raise PlanConfigError("sample_method = 'facets' is not available with surface = "
                                  "'collision' (the parts' union has no facets to decimate); "
                                  "use surface = 'mesh' (the default with facets) or "
                                  "sample_method 'even' or 'random'")

    def _known(self, name: str) -> None:
        """A name field's value is one of its declaration's (None where it may be)."""
        p = next(p for f, p in declared(PlanConfig) if f.name == name)
        value, valid = getattr(self, name), p.allowed_values()
        if value not in valid and not (value is None and p.optional):
            raise PlanConfigError(f"{name} = {value!r} is unknown; "
                                  f"{validate.suggest(str(value), valid)}valid: "
                                  f"{', '.join(valid)}")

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

