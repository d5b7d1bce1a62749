"""Results-folder ownership and file digests (harness.experiment.results): unit tests.

The end-to-end fault tests (truncate / delete / empty a task file, SIGKILL in the merge, a
Dask worker killed) run real sweeps in tests/experiment/test_sweep.py.
"""

from __future__ import annotations

import pytest

from harness.experiment.results import (
    RECORD,
    OutputFolderError,
    file_digest,
    plan_folder,
    remove_planned,
    verify_files,
    write_record,
)


def _sweep_folder(d, identity="cfg-a"):
    (d / "tasks").mkdir(parents=True)
    for name in ("grasps.csv", "trials.csv", "config.toml", "report.md", "roc.png"):
        (d / name).write_text("x\n")
    (d / "tasks" / "t0.grasps.csv").write_text("a,b\n1,2\n")
    (d / "tasks" / "t0.json").write_text("{}")
    write_record(d, identity, "done", files=["grasps.csv", "trials.csv", "config.toml",
                                             "report.md", "roc.png"])
    return d


def test_new_and_empty_folders_are_free(tmp_path):
    assert plan_folder(tmp_path / "new", "cfg").mode == "new"
    (tmp_path / "empty").mkdir()
    assert plan_folder(tmp_path / "empty", "cfg").mode == "new"
    assert not (tmp_path / "new").exists()  # inspecting creates nothing


def test_foreign_file_is_refused_and_kept(tmp_path):
    d = tmp_path / "V"
    (d / "tasks").mkdir(parents=True)
    (d / "tasks" / "important.txt").write_text("x")
    for kw in ({}, {"overwrite": True}, {"resume": True}):
        with pytest.raises(OutputFolderError, match=r"V holds 1 file\(s\) no sweep wrote "
                                                    r"\(tasks/important.txt\)"):
            plan_folder(d, "cfg", **kw)
    assert (d / "tasks" / "important.txt").read_text() == "x"


def test_own_folder_needs_resume_or_overwrite(tmp_path):
    d = _sweep_folder(tmp_path / "R")
    with pytest.raises(OutputFolderError, match="already holds this config's results.*--resume"):
        plan_folder(d, "cfg-a")
    assert plan_folder(d, "cfg-a", resume=True).mode == "resume"
    with pytest.raises(OutputFolderError, match="another config"):
        plan_folder(d, "cfg-b", resume=True)
    with pytest.raises(OutputFolderError, match="another sweep's results"):
        plan_folder(d, "cfg-b")
    plan = plan_folder(d, "cfg-b", overwrite=True)
    assert plan.mode == "overwrite" and (d / RECORD) in plan.remove
    assert "removing 8 file(s) of the previous sweep" in plan.describe_removal()
    assert (d / "grasps.csv").exists()  # nothing removed by planning
    remove_planned(plan)
    assert list(d.iterdir()) == []


def test_common_search_killed_mid_write_leaves_a_folder_that_resumes(tmp_path):
    """The atomic writer's temp file left in common/ by a killed run is the sweep's own
    (resume and overwrite accept it); a stray file there is still foreign: kept, never
    removed, and named."""
    d = _sweep_folder(tmp_path / "R")
    (d / "common").mkdir()
    (d / "common" / ".common.csv.abc12345.tmp").write_text("partial")
    assert plan_folder(d, "cfg-a", resume=True).mode == "resume"
    plan = plan_folder(d, "cfg-a", overwrite=True)
    assert d / "common" / ".common.csv.abc12345.tmp" in plan.remove
    (d / "common" / "notes.txt").write_text("mine")
    for kw in ({"resume": True}, {"overwrite": True}):
        plan = plan_folder(d, "cfg-a", **kw)
        assert d / "common" / "notes.txt" not in plan.remove
        assert plan.notes == ("keeping 1 file(s) no sweep wrote: common/notes.txt",)


def test_png_without_a_record_is_foreign(tmp_path):
    d = tmp_path / "P"
    d.mkdir()
    (d / "grasps.csv").write_text("x\n")  # an older harness's results: known name
    (d / "holiday.png").write_text("x")
    with pytest.raises(OutputFolderError, match="holiday.png"):
        plan_folder(d, "cfg", overwrite=True)


def test_output_that_is_a_file_or_under_one(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(OutputFolderError, match="is a file"):
        plan_folder(f, "cfg")
    with pytest.raises(OutputFolderError, match="is a file, not a folder"):
        plan_folder(f / "sub", "cfg")
    with pytest.raises(OutputFolderError, match="exclude each other"):
        plan_folder(tmp_path / "x", "cfg", resume=True, overwrite=True)
    with pytest.raises(OutputFolderError, match="nothing to resume"):
        plan_folder(tmp_path / "x", "cfg", resume=True)


def test_digest_detects_truncation_deletion_and_emptying(tmp_path):
    p = tmp_path / "t.trials.csv"
    p.write_text("a,b\n1,2\n3,4\n")
    d = file_digest(p)
    assert d["rows"] == 2 and d["bytes"] == 12 and len(d["sha256"]) == 64
    assert verify_files({"trials": p}, {"trials": d}) == ""
    p.write_text("a,b\n1,2\n3,")
    assert "changed (2 rows" in verify_files({"trials": p}, {"trials": d})
    p.write_text("")
    assert "0 rows, 0 bytes" in verify_files({"trials": p}, {"trials": d})
    p.unlink()
    assert "is missing" in verify_files({"trials": p}, {"trials": d})
    assert "no file digests" in verify_files({"trials": p}, None)


def test_folder_lock_is_reentrant_refuses_a_live_owner_and_takes_over_a_dead_one(tmp_path):
    import json
    import os
    import socket
    import subprocess
    import sys
    import warnings

    from harness.core.errors import HarnessWarning
    from harness.experiment.results import LOCK, FolderBusyError, folder_lock, lock_owner
    out = tmp_path / "new"
    with folder_lock(out) as path:
        assert json.loads(path.read_text())["pid"] == os.getpid()
        assert plan_folder(out, "cfg").mode == "new"  # the lock is not a result file
        with pytest.raises(OutputFolderError, match="does not exist"):
            plan_folder(out, "cfg", resume=True)  # as if the lock had not created it
        with folder_lock(out):  # re-entrant: the CLI holds it across run_sweep
            pass
        assert path.is_file()
    assert not out.exists()  # the lock was all the folder held: removed with it
    # a live owner (another process of this host) is refused, naming its pid
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out.mkdir()
        (out / LOCK).write_text(json.dumps({"pid": live.pid, "host": socket.gethostname(),
                                            "since": "now"}))
        assert lock_owner(out)["pid"] == live.pid
        with pytest.raises(FolderBusyError, match=f"another sweep \\(pid {live.pid}, since"):
            with folder_lock(out):
                pass
    finally:
        live.kill()
        live.wait()
    # now dead: taken over with a warning, released after
    assert lock_owner(out) is None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with folder_lock(out) as path:
            assert json.loads(path.read_text())["pid"] == os.getpid()
    assert [str(w.message) for w in caught if issubclass(w.category, HarnessWarning)] == [
        f"{out}: taking over the lock of a sweep that is no longer running "
        f"(pid {live.pid}, since now)"]
    assert not (out / LOCK).exists()
