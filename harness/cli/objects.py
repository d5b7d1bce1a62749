"""`harness objects`: the built-in objects and the shipped real meshes (models/), or the
mass properties of the objects a user names (a built-in, a model or a mesh file)."""

from __future__ import annotations

HELP = ("list built-in objects and shipped models (mass, extents, faces, rho, source), or "
        "describe the objects named (mass, centre of mass, repairs)")


def register(sub) -> None:
    from harness.geometry.objects import DEFAULT_DENSITY
    p = sub.add_parser("objects", help=HELP)
    p.add_argument("objects", nargs="*", metavar="NAME|PATH",
                   help="built-ins, models or mesh files to describe in full (mass, volume, "
                        "centre of mass, bounds, watertight, repairs); none: list them all")
    p.add_argument("--density", type=float, default=None,
                   help=f"kg/m^3 for the masses (default {DEFAULT_DENSITY:g})")
    p.add_argument("--scale", type=float, default=1.0,
                   help="mesh scale to metres for the named mesh files (default 1; "
                        "0.001 for millimetres)")
    p.set_defaults(handler=run)


def run(args) -> int:
    import pandas as pd

    from harness.geometry.loading import load_object
    from harness.geometry.models import load_manifest, shipped_model_names
    from harness.geometry.objects import DEFAULT_DENSITY
    from harness.geometry.primitives import BUILTINS
    density = DEFAULT_DENSITY if args.density is None else args.density
    if args.objects:
        # One column per object, one row per property: the numbers a user checks against
        # their CAD tool or trimesh before trusting a sweep (units in the row names).
        cols = {}
        for name in args.objects:
            o = load_object(name, scale=args.scale, density=density)
            lo, hi = o.bounds
            c = o.center_mass
            cols[name] = {
                "source": o.source, "mass_kg": f"{o.mass:.6g}", "volume_m3": f"{o.volume:.6g}",
                "density_kg_m3": f"{o.density:g}",
                "center_mass_m": f"({c[0]:.5g}, {c[1]:.5g}, {c[2]:.5g})",
                "bounds_min_m": f"({lo[0]:.5g}, {lo[1]:.5g}, {lo[2]:.5g})",
                "bounds_max_m": f"({hi[0]:.5g}, {hi[1]:.5g}, {hi[2]:.5g})",
                "extents_m": "({:.5g}, {:.5g}, {:.5g})".format(*o.extents),
                "rho_m": f"{o.rho:.5g}", "faces": str(o.face_count),
                "vertices": str(len(o.vertices)),
                "mass_from": "convex hull (not watertight)" if o.hull_mass_properties
                             else "mesh (watertight)",
                "repairs": "; ".join(o.warnings) or "none",
            }
        with pd.option_context("display.max_colwidth", None, "display.width", 200):
            print(pd.DataFrame(cols).to_string())
        return 0
    rows = [load_object(n, density=density).describe() | {"source": "built-in"}
            for n in BUILTINS]
    if shipped_model_names():
        for entry in load_manifest():
            row = load_object(entry.name, density=density).describe()
            rows.append(row | {"source": f"models/ ({entry.source_package} "
                                         f"{entry.source_version}, "
                                         f"{entry.license.split(' ')[0]})"})
    print(pd.DataFrame(rows).to_string(index=False))
    return 0
