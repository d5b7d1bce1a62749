"""One root exception for everything the harness refuses, with specific subclasses.

Messages say what went wrong *and* what would have worked, so a user can fix the
input without reading the source.
"""

from __future__ import annotations


class HarnessError(Exception):
    """Root of every error the harness raises on purpose."""


class MeshError(HarnessError):
    """An object mesh that cannot be used (missing, unreadable, empty, flat, NaN, too big)."""


class UnknownObjectError(MeshError):
    """A name that is neither a built-in object nor an existing file."""


class MeshFormatError(MeshError):
    """A mesh file whose bytes are not a mesh in its format (garbage, truncated, wrong suffix)."""


class NonFiniteMeshError(MeshError):
    """A mesh with NaN or infinite vertex coordinates (refused, never silently dropped)."""


class FlatMeshError(MeshError):
    """A mesh with (almost) no volume: a sheet, a sliver, collinear or coplanar points."""


class MultiBodyError(MeshError):
    """Several disjoint bodies in one mesh, which a grasp cannot hold as one rigid object."""


class GraspFileError(HarnessError):
    """A grasp CSV that is malformed (missing columns, NaN, non-unit normals)."""


class GraspSurfaceError(GraspFileError):
    """Grasp contacts that are not on the object (off the surface, millimetres, inward)."""


class ConfigError(HarnessError):
    """An experiment or protocol setting that is unknown, of the wrong type or out of range."""


class PlannerError(HarnessError):
    """Planner settings that cannot work (mu <= 0, time limit <= 0, unknown strategy...)."""


class SimulationError(HarnessError):
    """A scene that cannot be built or simulated."""


class OutputError(HarnessError):
    """An output path that cannot be written (a folder, read-only, parent is a file)."""


class CacheError(HarnessError):
    """A cache file that cannot be trusted (caught inside the cache: it is recomputed)."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM received (``signum``): the command stops, cleans up and exits
    128 + signum. ``message`` says what was kept and how to go on (one line), when known.

    A KeyboardInterrupt, so code that already cleans up on Ctrl-C does so on SIGTERM too.
    """

    def __init__(self, signum: int, message: str = ""):
        super().__init__(signum, message)
        self.signum, self.message = int(signum), message


class HarnessWarning(UserWarning):
    """Root of the warnings the harness issues (via the warnings module, so users see them)."""


class MeshWarning(HarnessWarning):
    """A mesh that was repaired or simplified: usable, but not exactly what the file says."""


class DecompositionWarning(HarnessWarning):
    """A convex decomposition that is usable but approximate (volume off, hull fallback)."""
