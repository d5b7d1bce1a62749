"""What users really do to a results folder and a config, through the CLI.

A user's own files in a results folder (any name, also one written while the sweep runs)
survive ``--overwrite``; ``--resume`` after a mesh file changed re-runs that mesh's tasks;
a contradiction between two fields, a bad ``--out`` / ``--workers`` / ``--scheduler`` or
``--resume`` without a sweep is one line and exit 2 before any folder or decomposition;
a sweep's default planner budget reads no clock (same tables beside a CPU hog); no lock
file is created where results are refused; ``harness report`` keeps a report.md the user
edited and says when a sweep is running in the folder.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

TINY = """
[sweep]
name = "tiny"
seed = 3
output = "{out}"
repetitions = 1
[objects]
names = ["box"]
[planner]
strategies = ["{strategy}"]
samples = {samples}
max_iterations = {iterations}
max_grasps = {max_grasps}
keep_grasps = 2
{planner_extra}
[simulation]
window_s = 0.1
{simulation}
[disturbances]
magnitudes = [0.5]
{disturbances}
"""


def _toml(d: Path, *, out: Path | str | None = None, strategy: str = "uniform",
          samples: int = 200, iterations: int = 2, max_grasps: int = 3,
          planner_extra: str = "", simulation: str = "", disturbances: str = "") -> Path:
    d.mkdir(parents=True, exist_ok=True)
    p = d / "tiny.toml"
    p.write_text(TINY.format(out=d / "results" if out is None else out, strategy=strategy,
                             samples=samples, iterations=iterations, max_grasps=max_grasps,
                             planner_extra=planner_extra, simulation=simulation,
                             disturbances=disturbances))
    return p


def _cli(*argv: str, cwd: Path | None = None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "harness.cli", *argv], text=True,
                          capture_output=True, timeout=600, cwd=cwd, **kw)


def _error_line(r: subprocess.CompletedProcess, command: str) -> str:
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(lines) == 1 and lines[0].startswith(f"harness {command}: error: "), r.stderr
    return lines[0]


def _evaluate(mesh: str, out: Path, *extra: str, cwd: Path | None = None):
    return _cli("evaluate", mesh, "--strategies", "near_cm", "--grasps", "2",
                "--repetitions", "1", "--out", str(out), "--quiet", *extra, cwd=cwd)


def _box_stl(path: Path, extents) -> Path:
    import trimesh
    trimesh.creation.box(extents=extents).export(path)
    return path


# ---------------------------------------------------------------------------------------
# a user's files
# ---------------------------------------------------------------------------------------
def test_overwrite_never_removes_a_users_files(tmp_path):
    """Notes and photos beside the results (names like the report's own .md and .png, and
    one in tasks/) are the user's: --overwrite replaces the sweep's files, keeps every byte
    of theirs and says so; the record never lists them."""
    out = tmp_path / "o"
    r = _evaluate("box", out)
    assert r.returncode == 0, r.stderr
    mine = {"my_notes.md": "notes\n", "my_photo.png": "not really a png",
            "thesis.txt": "chapter 1\n", "tasks/keep.txt": "mine too\n"}
    for name, text in mine.items():
        (out / name).write_text(text)
    r = _evaluate("box", out, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert "keeping 4 file(s) no sweep wrote" in r.stderr and "my_notes.md" in r.stderr
    assert all((out / n).read_text() == t for n, t in mine.items())
    assert (out / "grasps.csv").is_file() and (out / "report.md").is_file()
    files = json.loads((out / "sweep.json").read_text())["files"]
    assert not set(mine) & set(files) and "roc.png" in files


def test_a_file_written_while_the_sweep_runs_is_not_the_sweeps(tmp_path):
    """The record lists what the sweep's process wrote, never "every file there": a file
    the user saves into the folder mid-run is not listed, and --overwrite keeps it."""
    from harness.experiment.config import load_config
    from harness.experiment.pipeline import run_task
    from harness.experiment.results import read_record
    from harness.experiment.sweep import run_sweep

    def user_writes_mid_run(cfg, task, *, lock_dir):
        (Path(lock_dir).parent / "thesis.txt").write_text("written during the sweep\n")
        return run_task(cfg, task, lock_dir=lock_dir)

    cfg = load_config(_toml(tmp_path))
    out = tmp_path / "results"
    run_sweep(cfg, out_dir=out, workers=1, progress=False, runner=user_writes_mid_run)
    assert (out / "thesis.txt").is_file()
    files = read_record(out)["files"]
    assert "thesis.txt" not in files and "grasps.csv" in files
    res = run_sweep(cfg, out_dir=out, workers=1, progress=False, overwrite=True)
    assert res.removed > 0
    assert (out / "thesis.txt").read_text() == "written during the sweep\n"


def test_a_users_file_in_the_way_of_a_plot_is_kept_aside(tmp_path):
    """A file the sweep did not write, under a name the report is about to write (a
    roc.png of the user's in a folder whose sweep ran without a report), is moved to
    roc.png.orig with a warning, never written over."""
    out = tmp_path / "o"
    assert _evaluate("box", out, "--no-report").returncode == 0
    (out / "roc.png").write_bytes(b"the user's own roc curve")
    r = _cli("report", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    assert (out / "roc.png.orig").read_bytes() == b"the user's own roc curve"
    assert (out / "roc.png").read_bytes().startswith(b"\x89PNG")
    assert "roc.png was not written by this sweep: kept as roc.png.orig" in r.stderr


# ---------------------------------------------------------------------------------------
# resume after the mesh changed
# ---------------------------------------------------------------------------------------
def test_resume_after_the_mesh_file_changed_reruns_its_tasks(tmp_path):
    """The task identity is the mesh's bytes: replacing part.stl by another shape between
    two runs re-runs every task of it on --resume (no table mixes the two meshes)."""
    import pandas as pd
    mesh = _box_stl(tmp_path / "part.stl", (0.06, 0.04, 0.03))
    out = tmp_path / "o"
    r = _cli("evaluate", str(mesh), "--strategies", "near_cm", "random4sp", "--grasps", "2",
             "--repetitions", "1", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    before = pd.read_csv(out / "grasps.csv")
    _box_stl(mesh, (0.09, 0.05, 0.05))  # another shape, same name, same unit
    r = _cli("evaluate", str(mesh), "--strategies", "near_cm", "random4sp", "--grasps", "2",
             "--repetitions", "1", "--out", str(out), "--resume")
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("mesh file changed since it ran") == 2, r.stderr
    assert "2 re-run" in r.stdout, r.stdout
    after = pd.read_csv(out / "grasps.csv")
    # every contact of every grasp lies on the new box's faces (|x| = 0.045 on the x faces)
    pts = after[[f"p{i}_{a}" for i in range(4) for a in "xyz"]].to_numpy().reshape(-1, 3)
    half = [0.045, 0.025, 0.025]
    on_face = [abs(abs(p[k]) - half[k]) < 2e-3 for p in pts for k in range(3)]
    assert sum(on_face) >= len(pts)  # each contact on some face of the new box
    assert not after[["p0_x", "p0_y", "p0_z"]].equals(before[["p0_x", "p0_y", "p0_z"]])


# ---------------------------------------------------------------------------------------
# every config error before the first task
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("simulation, disturbances, names", [
    ("gravity = true", "g_multiples = true", ("g_multiples", "gravity = false")),
    ("grip_force_bounds = [0.1, 5.0]", "", ("grip_force_bounds", "finger_force_limit_ratio")),
    ("executions = 3", "", ("executions = 3", "identical executions")),
], ids=["g-with-gravity", "grip-above-limit", "executions-without-noise"])
def test_cross_field_errors_exit_2_before_any_folder(tmp_path, simulation, disturbances,
                                                     names):
    cfg = _toml(tmp_path, simulation=simulation, disturbances=disturbances)
    line = _error_line(_cli("run", str(cfg)), "run")
    assert all(n in line for n in names), line
    assert not (tmp_path / "results").exists()


def test_evaluate_checks_its_options_before_the_decomposition(tmp_path):
    """Each of these is refused in one line before CoACD runs: the mesh is new, so a run
    that got as far as the decomposition would have written its parts to the cache."""
    mesh = _box_stl(tmp_path / "fresh.stl", (0.05, 0.03, 0.02))
    cache = tmp_path / "cache"
    env = {**os.environ, "HARNESS_CACHE_DIR": str(cache)}
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    refused = socket.socket()  # bound, not listening: a connection is refused
    refused.bind(("127.0.0.1", 0))
    port = refused.getsockname()[1]
    try:
        cases = {
            ("--out", str(a_file)): "is a file",
            ("--out", str(a_file / "sub")): "is a file, not a folder",
            ("--out", ""): "empty",
            ("--out", "/"): "root",
            ("--workers", "-1"): "--workers -1",
            ("--resume",): "nothing to resume",
            ("--scheduler", f"tcp://127.0.0.1:{port}"): "cannot connect",
            ("--grasps", "0"): "--grasps 0 is out of range",
            ("--grasps", "1000000000"): "allowed an integer in [1, 1000]",
        }
        for argv, want in cases.items():
            r = subprocess.run([sys.executable, "-m", "harness.cli", "evaluate", str(mesh),
                                "--strategies", "near_cm", "--repetitions", "1",
                                "--out", str(tmp_path / "o"), *argv], text=True,
                               capture_output=True, timeout=300, env=env, cwd=tmp_path)
            line = _error_line(r, "evaluate")
            assert want in line, (argv, line)
            assert "/proc" not in line
    finally:
        refused.close()
    assert not (tmp_path / "o").exists()
    assert not cache.exists() or not any(cache.rglob("*.npz")), list(cache.rglob("*"))


def test_results_are_refused_in_system_folders_without_a_lock_file(tmp_path, monkeypatch):
    """``output = "/etc"`` and a folder inside the package are refused before a lock file
    (or the folder) is created there."""
    import harness
    from harness.cli.app import main
    from harness.experiment import results
    made: list[Path] = []
    real = results._acquire
    monkeypatch.setattr(results, "_acquire", lambda d: made.append(d) or real(d))
    pkg = Path(harness.__file__).parent
    for out in ("/etc", str(pkg / "results-here")):
        assert main(["run", str(_toml(tmp_path, out=out)), "--quiet"]) == 2
        assert not (Path(out) / "tiny").exists()
    assert made == []


# ---------------------------------------------------------------------------------------
# a deterministic default budget
# ---------------------------------------------------------------------------------------
def _hogs(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def test_a_sweep_without_time_limit_reads_no_clock(tmp_path):
    """max_iterations and no time_limit_s: the planner stops on its iteration budget alone
    (PlanConfig's 0.5 s would cut near_cm's ~1 s enumeration, by an amount that depends
    on the load), so the tables beside two CPU hogs equal the idle ones byte for byte."""
    import pandas as pd

    from harness.experiment.config import load_config
    cfg_path = _toml(tmp_path, strategy="near_cm", samples=400, iterations=4,
                     max_grasps=2000)
    assert load_config(cfg_path).plan_config("near_cm", 0.5).time_limit_s is None
    r = _cli("run", str(cfg_path), "--output", str(tmp_path / "idle"), "--quiet",
             "--no-report")
    assert r.returncode == 0, r.stderr
    hogs = _hogs(2)
    try:
        r = _cli("run", str(cfg_path), "--output", str(tmp_path / "loaded"), "--quiet",
                 "--no-report")
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert r.returncode == 0, r.stderr
    for t in ("grasps.csv", "trials.csv", "summary.csv"):
        assert (tmp_path / "idle" / t).read_bytes() == (tmp_path / "loaded" / t).read_bytes()
    for d in ("idle", "loaded"):
        timings = pd.read_csv(tmp_path / d / "timings.csv")
        assert (timings["stopped_by"] == "max_iterations").all(), timings["stopped_by"]


# ---------------------------------------------------------------------------------------
# harness report
# ---------------------------------------------------------------------------------------
def test_report_keeps_a_report_md_the_user_edited(tmp_path):
    out = tmp_path / "o"
    assert _evaluate("box", out).returncode == 0
    (out / "report.md").write_text("# my edited findings\n")
    r = _cli("report", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    assert (out / "report.md.orig").read_text() == "# my edited findings\n"
    assert (out / "report.md").read_text().startswith("# ")
    assert "was edited after the sweep wrote it: kept as report.md.orig" in r.stderr
    r = _cli("report", str(out), "--quiet")  # the harness's own report: replaced silently
    assert r.returncode == 0 and "edited" not in r.stderr, r.stderr
    assert not (out / "report.md.orig.1").exists()
    # the same through a resumed run, which writes the report again
    (out / "report.md").write_text("second edit\n")
    r = _evaluate("box", out, "--resume")
    assert r.returncode == 0, r.stderr
    assert (out / "report.md.orig.1").read_text() == "second edit\n"
    # the kept copies are the user's, not the sweep's: --overwrite keeps them
    r = _evaluate("box", out, "--overwrite")
    assert r.returncode == 0 and "keeping 2 file(s) no sweep wrote" in r.stderr, r.stderr
    assert (out / "report.md.orig").read_text() == "# my edited findings\n"


def test_report_in_a_folder_a_sweep_is_writing_says_so(tmp_path):
    out = tmp_path / "o"
    assert _evaluate("box", out).returncode == 0
    from harness.experiment.results import LOCK, _pid_start
    (out / LOCK).write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                        "start": _pid_start(os.getpid()),
                                        "since": "2026-12-24T10:00:00"}))
    line = _error_line(_cli("report", str(out)), "report")
    assert f"a sweep is running in it (pid {os.getpid()}" in line, line
    assert "--resume" not in line


def test_a_unicode_object_name_prints_no_font_warnings(tmp_path):
    mesh = _box_stl(tmp_path / "箱の部品.stl", (0.05, 0.03, 0.02))
    r = _cli("evaluate", str(mesh), "--strategies", "near_cm", "--grasps", "2",
             "--repetitions", "1", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert "Glyph" not in r.stderr and "UserWarning" not in r.stderr, r.stderr
    assert (tmp_path / "o" / "report.md").is_file()

