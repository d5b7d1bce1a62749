"""Plots kept from the last report: a PNG whose inputs did not change is not drawn again.

report.json ``drawn`` records, for each PNG the report wrote, the key of what it was
drawn from (:func:`inputs_key`: the tables' SHA-256, the config values it uses, the
source of the code that draws it, matplotlib's version) and the PNG's own SHA-256, and
for a rendered trial what its re-simulation gave (``meta``, which its caption states). A
re-run of ``harness report`` keeps a PNG only when both still match, so a first report
(no report.json, or one from an older harness) draws everything, and a PNG edited or
deleted since is drawn again.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

# what the plots' pixels depend on, besides their inputs (relative to the package)
DRAWING_CODE = ("report/plots.py", "report/pictures.py", "report/tables.py", "report/values.py",
                "report/predictors.py", "report/breaking.py", "report/strategies.py",
                "report/fidelity.py", "core/stats.py", "analytic/friction.py",
                "geometry/objects.py", "geometry/primitives.py", "geometry/loading.py",
                "report/rendered.py", "report/rendering.py", "sim/render.py")

# and the libraries that draw them or build and decimate the meshes
DRAWING_PACKAGES = ("matplotlib", "numpy", "trimesh", "fast-simplification", "pillow")


def _code_digest() -> str:
    import importlib.metadata

    import harness
    h = hashlib.sha256()
    root = Path(harness.__file__).resolve().parent
    for rel in DRAWING_CODE:
        p = root / rel
        h.update(rel.encode() + b"\0" + (p.read_bytes() if p.is_file() else b"") + b"\0")
    for dist in DRAWING_PACKAGES:
        try:
            h.update(f"{dist} {importlib.metadata.version(dist)}\0".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{dist} -\0".encode())
    return h.hexdigest()


def inputs_key(code: str, *inputs) -> str:
    """SHA-256 of ``code`` (:func:`_code_digest`) and ``inputs`` (JSON-able values)."""
    text = json.dumps(inputs, sort_keys=True, default=str)
    return hashlib.sha256((code + "\0" + text).encode()).hexdigest()


def mesh_stat(source: str) -> list:
    """[size, mtime_ns] of a mesh file (a built-in's name: [])."""
    p = Path(source).expanduser()
    try:
        st = p.stat() if p.is_file() else None
    except OSError:
        st = None
    return [st.st_size, st.st_mtime_ns] if st else []


class Drawn:
    """The PNGs of one report: which the last report left intact (:meth:`kept`) and the
    record of every PNG of this one (:attr:`record`, report.json ``drawn``)."""

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.code = _code_digest()
        self.record: dict[str, dict] = {}
        try:
            rep = json.loads((self.out_dir / "report.json").read_text(encoding="utf-8"))
            prev = rep.get("drawn") if isinstance(rep, dict) else None
        except (OSError, ValueError):
            prev = None
        self._prev = prev if isinstance(prev, dict) else {}

    def key(self, *inputs) -> str:
        return inputs_key(self.code, *inputs)

    def kept(self, name: str, key: str) -> bool:
        """True (and recorded) when ``name`` was drawn from ``key`` by the last report
        and the file is still the one it wrote."""
        return self.kept_meta(name, key) is not None

    def kept_meta(self, name: str, key: str) -> dict | None:
        """:meth:`kept`, answering the ``meta`` recorded with the PNG ({} when none)
        instead of True, and None instead of False."""
        prev = self._prev.get(name)
        if not isinstance(prev, dict) or prev.get("key") != key:
            return None
        sha = _file_sha256(self.out_dir / name)
        if sha is None or sha != prev.get("sha256"):
            return None
        meta = prev.get("meta") if isinstance(prev.get("meta"), dict) else {}
        self.record[name] = {"key": key, "sha256": sha} | ({"meta": meta} if meta else {})
        return meta

    def add(self, name: str, key: str, meta: dict | None = None) -> None:
        """Record ``name``, just drawn from ``key`` (``meta``: what else its caption
        states, kept with it)."""
        sha = _file_sha256(self.out_dir / name)
        if sha is not None:
            self.record[name] = {"key": key, "sha256": sha} | ({"meta": meta} if meta else {})


def _file_sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None
