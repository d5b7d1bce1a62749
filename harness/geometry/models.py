"""The meshes shipped in the top-level ``models/`` folder, found by name.

``models/manifest.toml`` lists them (one ``[[model]]`` table each; written by
``models/convert.py``). This module finds that folder, reads and validates the
manifest, and maps a model name to its file. It does not load meshes: that is
:func:`harness.geometry.loading.load_object`'s job, given :func:`model_path`.

Where the folder is looked for, first match wins:

1. ``<repository>/models``: a source checkout or an editable install;
2. ``<prefix>/share/grasp-harness/models`` for the interpreter's prefixes
   (``sys.prefix``, the scheme's data path, the user base): a regular
   ``pip install .``, which ships ``models/`` as data files.
"""

from __future__ import annotations

import difflib
import site
import sys
import sysconfig
import tomllib
from dataclasses import dataclass
from pathlib import Path

from harness.core.errors import HarnessError, MeshError, UnknownObjectError

MANIFEST_NAME = "manifest.toml"
INSTALLED_SUBDIR = Path("share") / "grasp-harness" / "models"

_STR_KEYS = ("name", "file", "source_package", "source_version", "license",
             "original_file", "notes")
REQUIRED_KEYS = (*_STR_KEYS, "scale", "watertight", "faces", "extents_m")


def candidate_dirs() -> list[Path]:
    """Every folder that may hold the models, in the order they are tried."""
    repo = Path(__file__).resolve().parents[2] / "models"
    prefixes = [sys.prefix, sysconfig.get_path("data"), getattr(site, "USER_BASE", None)]
    out = [repo]
    for prefix in prefixes:
        if prefix:
            path = Path(prefix) / INSTALLED_SUBDIR
            if path not in out:
                out.append(path)
    return out


def find_models_dir() -> Path:
    """The first candidate folder with a manifest (the repository's if none has one)."""
    dirs = candidate_dirs()
    for path in dirs:
        if (path / MANIFEST_NAME).is_file():
            return path
    return dirs[0]


MODELS_DIR: Path = find_models_dir()


@dataclass(frozen=True)
class ModelEntry:
    """One ``[[model]]`` table of the manifest; ``path`` is the mesh file."""

    name: str
    file: str
    path: Path
    source_package: str
    source_version: str
    license: str
    original_file: str
    scale: float
    watertight: bool
    faces: int
    extents_m: tuple[float, float, float]
    notes: str
    category: str = ""
    scanned: bool = False

    def describe(self) -> dict[str, object]:
        """A flat row for listings (``harness objects``)."""
        return {"name": self.name, "category": self.category, "scanned": self.scanned,
                "faces": self.faces, "watertight": self.watertight,
                "extents_m": " x ".join(f"{e:.3f}" for e in self.extents_m),
                "source": f"{self.source_package} {self.source_version}",
                "license": self.license}


def _entry(raw: object, index: int, models_dir: Path, manifest: Path) -> ModelEntry:
    where = f"{manifest}: [[model]] #{index + 1}"
    if not isinstance(raw, dict):
        raise MeshError(f"{where} is not a table")
    if isinstance(raw.get("name"), str):
        where += f" ({raw['name']!r})"
    missing = [k for k in REQUIRED_KEYS if k not in raw]
    if missing:
        raise MeshError(f"{where} lacks key(s) {', '.join(missing)}; every model needs "
                        f"{', '.join(REQUIRED_KEYS)}")
    for key in _STR_KEYS:
        if not isinstance(raw[key], str) or (key != "notes" and not raw[key].strip()):
            raise MeshError(f"{where}: {key} must be a non-empty string, got {raw[key]!r}")
    scale, faces, wt, ext = raw["scale"], raw["faces"], raw["watertight"], raw["extents_m"]
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not scale > 0:
        raise MeshError(f"{where}: scale must be a positive number, got {scale!r}")
    if isinstance(faces, bool) or not isinstance(faces, int) or faces < 4:
        raise MeshError(f"{where}: faces must be an integer >= 4, got {faces!r}")
    if not isinstance(wt, bool):
        raise MeshError(f"{where}: watertight must be true or false, got {wt!r}")
    if (not isinstance(ext, list) or len(ext) != 3
            or not all(isinstance(e, int | float) and not isinstance(e, bool) and e > 0
                       for e in ext)):
        raise MeshError(f"{where}: extents_m must be three positive numbers (metres), "
                        f"got {ext!r}")
    for key, kind in (("category", str), ("scanned", bool)):
        if key in raw and not isinstance(raw[key], kind):
            raise MeshError(f"{where}: {key} must be a {kind.__name__}, got {raw[key]!r}")
    path = models_dir / raw["file"]
    if not path.is_file():
        raise MeshError(f"{where}: mesh file {path} does not exist; re-create the models "
                        f"with models/convert.py (see models/README.md)")
    return ModelEntry(
        name=raw["name"], file=raw["file"], path=path,
        source_package=raw["source_package"], source_version=raw["source_version"],
        license=raw["license"], original_file=raw["original_file"], scale=float(scale),
        watertight=wt, faces=faces, extents_m=tuple(float(e) for e in ext),
        notes=raw["notes"], category=raw.get("category", ""),
        scanned=raw.get("scanned", False))


def load_manifest(models_dir: Path | str | None = None) -> list[ModelEntry]:
    """The validated manifest entries, in file order.

    Raises :class:`MeshError` for a missing or unreadable manifest, a missing key or
    a value of the wrong type, a duplicate name, or a mesh file that is not there.
    """
    folder = Path(models_dir) if models_dir is not None else MODELS_DIR
    manifest = folder / MANIFEST_NAME
    if not manifest.is_file():
        tried = ", ".join(str(p) for p in candidate_dirs()) if models_dir is None else folder
        raise MeshError(f"no model manifest found (looked for {MANIFEST_NAME} in: {tried}); "
                        "a non-editable install needs models/ shipped as data files")
    try:
        data = tomllib.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise MeshError(f"cannot read {manifest}: {exc}") from exc
    tables = data.get("model")
    if not isinstance(tables, list) or not tables:
        raise MeshError(f"{manifest} has no [[model]] table")
    entries = [_entry(raw, i, folder, manifest) for i, raw in enumerate(tables)]
    seen: set[str] = set()
    for entry in entries:
        if entry.name in seen:
            raise MeshError(f"{manifest}: model name {entry.name!r} appears more than once")
        seen.add(entry.name)
    return entries


def model_names(models_dir: Path | str | None = None) -> list[str]:
    """Names of the shipped models, in manifest order."""
    return [e.name for e in load_manifest(models_dir)]


def get_model(name: str, models_dir: Path | str | None = None) -> ModelEntry:
    """The manifest entry called ``name``; :class:`UnknownObjectError` if none is."""
    entries = load_manifest(models_dir)
    for entry in entries:
        if entry.name == name:
            return entry
    names = [e.name for e in entries]
    close = difflib.get_close_matches(str(name), names, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise UnknownObjectError(f"unknown model {name!r}{hint}; valid models: {', '.join(names)}")


def model_path(name: str, models_dir: Path | str | None = None) -> Path:
    """Path of the mesh file of the model called ``name`` (metres, own frame)."""
    return get_model(name, models_dir).path


def shipped_model_names() -> list[str]:
    """The models' names, or [] when this installation has no models/ folder."""
    try:
        return model_names()
    except HarnessError:
        return []


def shipped_model_path(name: str) -> Path | None:
    """The mesh file of model ``name``, or None when there is no such model."""
    return model_path(name) if name in shipped_model_names() else None


def is_named_object(name: str) -> bool:
    """A built-in's or a shipped model's name (what load_object takes by name), not a path."""
    from harness.geometry.primitives import BUILTINS
    return name in BUILTINS or name in shipped_model_names()


def resolve_mesh_path(name: str, base_dir: str | Path) -> Path:
    """A mesh path as a config names it: relative paths are relative to ``base_dir``."""
    p = Path(name).expanduser()
    return p if p.is_absolute() else Path(base_dir) / p


def object_source(name: str, base_dir: str | Path) -> str:
    """What load_object gets for an object a config names: a built-in or model name as
    it is, a mesh path resolved against ``base_dir`` (the config file's folder)."""
    return name if is_named_object(name) else str(resolve_mesh_path(name, base_dir))
