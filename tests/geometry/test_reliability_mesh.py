"""Mesh input through the command line: the unit guess, the parts cache's trust in a
file, and the loader's refusals and repairs.

Each test runs `harness ...` in process (``harness.cli.main``). Where a test is about what
happens before the sweep (the unit guess, the loaded object, its convex parts), the sweep
itself is replaced by a stub: the lines before it are the behaviour under test, and a
sweep would cost seconds per case without looking at any of it.
"""

from __future__ import annotations

import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import trimesh

from harness.cli import main
from harness.geometry.decomposition import clear_memory_cache

ROOT = Path(__file__).resolve().parents[2]
UNITS = ("metres", "centimetres", "millimetres")


@pytest.fixture
def no_sweep(monkeypatch):
    """`harness evaluate` up to the sweep: units, load, repairs and convex parts, no run."""
    import harness.cli.run as run
    monkeypatch.setattr(run, "execute", lambda cfg, args, **kw: 0)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache folder of this test's own, and no in-process decompositions."""
    root = tmp_path / "cache"
    monkeypatch.setenv("HARNESS_CACHE_DIR", str(root))
    clear_memory_cache()
    yield root
    clear_memory_cache()


def box_file(path: Path, extent: float) -> Path:
    """A box whose largest extent is ``extent`` file units (sides 1 : 2/3 : 1/3), as OBJ:
    its text keeps the corners +-extent/2 exact, where STL's float32 moves a boundary."""
    trimesh.creation.box((extent, extent * 2 / 3, extent / 3)).export(path)
    return path


def evaluate(capsys, *args: str) -> tuple[int, list[str]]:
    rc = main(["evaluate", *args, "--strategies", "near_cm", "--grasps", "2",
               "--repetitions", "1"])
    return rc, [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def guessed(lines: list[str]) -> str:
    """The unit the `scale ...: reading the mesh in UNIT` line names."""
    found = [m.group(1) for line in lines
             for m in [re.search(r"reading the mesh in (\w+)", line)] if m]
    assert len(found) == 1, lines
    return found[0]


def unit_warnings(lines: list[str]) -> list[str]:
    """The unit guess's warnings (the loader's own size warning says "hand-held")."""
    return [line for line in lines if "warning:" in line and "hand-sized" in line]


# ---- A: the unit guess ---------------------------------------------------------------------
def test_15_units_is_centimetres_with_a_warning_naming_millimetres(tmp_path, capsys,
                                                                   no_sweep, cache):
    # 15 cm written in centimetres; read as millimetres it would be a 1.5 cm, 0.4 g toy
    rc, err = evaluate(capsys, str(box_file(tmp_path / "cup15.obj", 15.0)),
                       "--out", str(tmp_path / "out"))
    assert rc == 0, err
    assert guessed(err) == "centimetres"
    warned = unit_warnings(err)
    assert len(warned) == 1, err
    assert "cup15.obj" in warned[0] and "millimetres" in warned[0]
    assert "--scale 0.001" in warned[0]  # how to pick the other reading
    described = [line for line in err if "cup15.obj:" in line and " kg" in line]
    assert described and "15 x 10 x 5 cm" in described[0], err


@pytest.mark.parametrize(("extent", "unit"), [(0.2, "metres"), (150.0, "millimetres")])
def test_one_hand_sized_reading_is_taken_without_a_warning(tmp_path, capsys, no_sweep,
                                                           cache, extent, unit):
    rc, err = evaluate(capsys, str(box_file(tmp_path / "part.obj", extent)),
                       "--out", str(tmp_path / "out"))
    assert rc == 0, err
    assert guessed(err) == unit
    assert unit_warnings(err) == []
    assert not any("hand-held" in line or "hand-sized" in line for line in err), err


# Boundaries (largest extent in file units): hand-held is 1-50 cm inclusive, and of two
# hand-held readings the one nearer 10 cm on a log scale is taken (cm below 31.62 units).
@pytest.mark.parametrize(("extent", "unit", "warns"), [
    (0.01, "metres", False), (0.5, "metres", False),       # 1 cm and 50 cm: hand-held
    (0.0099, "metres", True), (0.7, "metres", True),       # no unit is hand-held
    (1.0, "centimetres", False), (9.99, "centimetres", False),
    (10.0, "centimetres", True), (31.6, "centimetres", True),   # 10 mm is hand-held too
    (31.7, "millimetres", True), (50.0, "millimetres", True),   # 50 cm is hand-held too
    (50.5, "millimetres", False), (500.0, "millimetres", False),
    (510.0, "millimetres", True),                           # 51 cm: not hand-held
])
def test_unit_boundaries(tmp_path, capsys, no_sweep, cache, extent, unit, warns):
    rc, err = evaluate(capsys, str(box_file(tmp_path / "b.obj", extent)),
                       "--out", str(tmp_path / "out"))
    assert rc == 0, err
    assert guessed(err) == unit
    assert bool(unit_warnings(err)) == warns, err


def test_too_large_even_in_millimetres_is_refused_without_suggesting_millimetres(
        tmp_path, capsys):
    rc, err = evaluate(capsys, str(box_file(tmp_path / "hall.obj", 5000.0)),
                       "--out", str(tmp_path / "out"))
    assert rc == 2, err
    error = [line for line in err if "error:" in line]
    assert len(error) == 1 and "5 m across at scale 0.001" in error[0], err
    assert "almost surely in millimetres" not in error[0]
    assert any("no unit makes it hand-sized" in line for line in err), err
    assert not (tmp_path / "out").exists()


def test_meshes_in_different_units_are_still_refused(tmp_path, capsys):
    a = box_file(tmp_path / "a.obj", 0.2)
    b = box_file(tmp_path / "b.obj", 150.0)
    rc, err = evaluate(capsys, str(a), str(b), "--out", str(tmp_path / "out"))
    assert rc == 2 and len(err) == 1, err
    assert "different units" in err[0] and "--scale" in err[0]
    assert not (tmp_path / "out").exists()


def _ranges(text: str) -> list[tuple[float, float, str]]:
    return [(float(a), float(b), u) for a, b, u in re.findall(
        r"(\d+(?:\.\d+)?)\s*[-–]\s*(\d+(?:\.\d+)?)\s*(?:→\s*)?(metres|centimetres|"
        r"millimetres)", text)]


def test_help_and_readme_state_the_boundaries_the_code_uses(capsys):
    from harness.experiment.evaluate import guess_scale
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    readme = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    sentence = readme[readme.index("The unit is guessed"):][:500]
    for text in (help_text, sentence):
        ranges = _ranges(text)
        assert [u for _, _, u in ranges] == list(UNITS), text
        for lo, hi, unit in ranges:
            for inside in (lo * 1.001, hi * 0.999):
                notes: list[str] = []
                assert guess_scale(inside, notes)[1] == unit, (text, inside)
                assert not any("no unit" in n for n in notes), (inside, notes)
            for outside in (lo * 0.99, hi * 1.01):  # another unit, or not hand-held
                notes = []
                assert guess_scale(outside, notes)[1] != unit or notes, (text, outside)
        # where two units are hand-held: a warning at both ends, none just outside
        lo, hi = map(float, re.search(r"two (?:units )?(?:fit|do) \((\d+)[-–](\d+)",
                                      text).groups())
        for extent, warns in ((lo, True), (hi, True), (lo * 0.99, False), (hi * 1.01, False)):
            notes = []
            guess_scale(extent, notes)
            assert bool(notes) == warns, (text, extent, notes)


# ---- B: cached convex parts must sit on the mesh ------------------------------------------
def test_cached_parts_moved_1_5mm_are_recomputed(tmp_path, capsys, no_sweep, cache):
    # l_shape: a real CoACD run of a fraction of a second (3 parts)
    from harness.core.cache import ArrayCache

    def run() -> str:
        clear_memory_cache()  # each `harness` command is a new process
        rc, err = evaluate(capsys, "l_shape", "--out", str(tmp_path / "out"))
        assert rc == 0, err
        parts = [line for line in err if "convex part(s)" in line]
        assert len(parts) == 1, err
        return "\n".join(err)

    assert "(coacd, computed)" in run()
    assert "(coacd, disk)" in run()  # the genuine file is trusted
    (path,) = (cache / "coacd").glob("*.npz")
    with np.load(path, allow_pickle=False) as z:
        version = int(z["__version__"])
        data = {k: z[k] for k in z.files if not k.startswith("__")}
    for i in range(int(data["n_parts"])):
        data[f"v{i}"] = data[f"v{i}"] + [0.0015, 0.0, 0.0]
    # re-saved as the cache writes: a new checksum over the moved parts, same key
    assert ArrayCache("coacd", version).save(path.stem, data, cache)
    err = run()
    assert "(coacd, computed)" in err
    warned = [line for line in err.splitlines() if "cached convex parts ignored" in line]
    assert len(warned) == 1, err
    assert "off-centre" in warned[0] and "+1.5 mm along x" in warned[0]
    assert "(coacd, disk)" in run()  # recomputed and overwritten: trusted again


# ---- C: the loader's refusals and repairs -------------------------------------------------
def _png() -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 2, 1, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00" + b"\xff\x00\x00" * 2)) + chunk(b"IEND", b""))


def _nan_box(path: Path) -> Path:
    box = trimesh.creation.box((0.06, 0.04, 0.03))
    v = np.array(box.vertices)
    v[0] = np.nan
    trimesh.Trimesh(v, box.faces, process=False).export(path)
    return path


@pytest.mark.parametrize("scale", [[], ["--scale", "1"]])
@pytest.mark.parametrize("what", ["png", "nan"])
def test_unusable_file_is_one_line_naming_the_file_and_the_fault(tmp_path, capsys, what,
                                                                 scale):
    if what == "png":
        path = tmp_path / "photo.stl"
        path.write_bytes(_png())
    else:
        path = _nan_box(tmp_path / "scan.stl")
    out = tmp_path / "out"
    rc, err = evaluate(capsys, str(path), *scale, "--out", str(out))
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("harness evaluate: error: "), err
    assert str(path) in err[0] and "Traceback" not in err[0]
    if what == "png":
        assert "not a readable mesh" in err[0] and "PNG" in err[0], err
        assert "charset" not in err[0] and "OBJ, STL or PLY" in err[0]
    else:
        assert "NaN" in err[0] and "no extent" not in err[0], err
    assert not out.exists()


def _inverted_box(path: Path) -> Path:
    box = trimesh.creation.box((0.06, 0.04, 0.03))
    inside_out = trimesh.Trimesh(box.vertices, np.asarray(box.faces)[:, ::-1], process=False)
    assert inside_out.is_watertight and inside_out.volume < 0
    inside_out.export(path)
    return path


def test_inverted_normals_are_listed_as_a_repair(tmp_path, capsys, no_sweep, cache):
    path = _inverted_box(tmp_path / "inside_out.stl")
    rc, err = evaluate(capsys, str(path), "--out", str(tmp_path / "out"))
    assert rc == 0, err
    line = next(line for line in err if "inside_out.stl:" in line and " kg" in line)
    assert "repaired:" in line and "inverted normals" in line, err
    rc = main(["objects", str(path)])
    err = capsys.readouterr().err
    assert rc == 0 and "warning:" in err and "inverted normals" in err, err


def test_inverted_mesh_closed_only_by_a_sliver_is_turned_outward(tmp_path, capsys):
    # A T-junction closed by a zero-area face: watertight as written, open once the
    # sliver is dropped, so trimesh's inversion fix skips the surface and only the mass
    # copy was turned; the samples' normals pointed into the object.
    from harness.geometry.loading import load_object
    box = trimesh.creation.box((0.06, 0.04, 0.03))
    v, f = np.asarray(box.vertices, float), np.asarray(box.faces)
    a, b, c = f[0]
    v = np.vstack([v, (v[a] + v[b]) / 2])
    m = len(v) - 1
    f = np.vstack([f[1:], [[a, m, c], [m, b, c], [a, b, m]]])[:, ::-1]
    path = tmp_path / "sliver.obj"
    trimesh.Trimesh(v, f, process=False).export(path)
    rc = main(["objects", str(path)])
    err = capsys.readouterr().err
    assert rc == 0 and "inverted normals" in err, err
    with pytest.warns(UserWarning, match="inverted normals"):
        obj = load_object(path)
    s = obj.surface_samples(64)
    assert np.all(np.einsum("ij,ij->i", s.points - obj.center_mass, s.normals) > 0)
