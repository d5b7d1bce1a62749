"""A sweep's results folder: who owns it, what may be removed, and what its files must be.

Issue 11: ``harness run`` used to delete ``<output>/tasks/`` without asking, overwrite an
older sweep's results silently, and trust a task's done marker without looking at its
files. The rules here:

* **Ownership.** A results folder belongs to one sweep, recorded in ``sweep.json`` (the
  resolved config's identity, and once a run has finished the list of files it wrote).
  A sweep writes only into an empty or new folder, or into its own folder with
  ``--resume`` (same resolved config), or into a previous sweep's folder with
  ``--overwrite``, which removes that sweep's files (and says which). Files that no sweep
  wrote are never removed: their presence is an error naming the folder and the files.
* **Nothing is deleted before validation.** :func:`plan_folder` only inspects and returns
  what would be removed; the caller removes (:func:`remove_planned`) once the config has
  been validated and the executor has started.
* **Verified files.** A task's marker carries each file's row count and SHA-256
  (:func:`file_digest`); :func:`verify_files` re-checks them before a task is trusted on
  ``--resume`` or merged.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from harness.core.errors import OutputError
from harness.core.io import write_json_atomic

RECORD = "sweep.json"
RECORD_FORMAT = 1
TASKS_DIR = "tasks"
# Top-level files a sweep (run + merge + report) writes. Plots are named by the report;
# any PNG/Markdown is accepted in a folder that has a sweep record.
SWEEP_FILES = ("config.toml", "provenance.json", "grasps.csv", "trials.csv", "summary.csv",
               "timings.csv", "task_errors.csv", "report.md", "report.json", RECORD)
SWEEP_PATTERNS = ("*.png", "*.md", ".*.tmp")
# Task files: <task_id>.grasps.csv / .trials.csv / .json, and the atomic writer's temp files.
TASK_PATTERNS = ("*.grasps.csv", "*.trials.csv", "*.json", ".*.tmp", "*.lock")
# The common-grasp search's folder (harness.experiment.common.COMMON_DIR): its files are
# listed in the record; a run killed mid-write leaves the atomic writer's temp files there.
COMMON_DIR = "common"
COMMON_PATTERNS = (".*.tmp",)
MAX_LISTED = 5  # files named in a message; the count says how many more


class OutputFolderError(OutputError):
    """A results folder the sweep may not write into (foreign files, another config)."""


@dataclass(frozen=True)
class FolderPlan:
    """What a sweep will do with its results folder (nothing done yet)."""

    out_dir: Path
    mode: str                       # "new" | "resume" | "overwrite"
    remove: tuple[Path, ...] = ()   # files to remove once validation and start-up succeeded
    notes: tuple[str, ...] = field(default=())

    def describe_removal(self) -> str:
        if not self.remove:
            return ""
        names = [str(p.relative_to(self.out_dir)) for p in self.remove[:MAX_LISTED]]
        more = len(self.remove) - len(names)
        return (f"--overwrite: removing {len(self.remove)} file(s) of the previous sweep in "
                f"{self.out_dir}: {', '.join(names)}{f' and {more} more' if more else ''}")


# ---------------------------------------------------------------------------------------
# file digests
# ---------------------------------------------------------------------------------------
def file_digest(path: str | Path) -> dict:
    """``{"rows", "bytes", "sha256"}`` of a CSV: data rows = lines after the header."""
    data = Path(path).read_bytes()
    lines = data.count(b"\n") + (1 if data and not data.endswith(b"\n") else 0)
    return {"rows": max(lines - 1, 0), "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest()}


def verify_files(files: dict[str, str | Path], digests: object) -> str:
    """"" when every file exists with its recorded digest, else why not (one phrase)."""
    if not isinstance(digests, dict):
        return "the marker has no file digests (written by an older version)"
    for key, path in files.items():
        want = digests.get(key)
        p = Path(path)
        if not isinstance(want, dict) or "sha256" not in want:
            return f"the marker has no digest for {p.name}"
        if not p.is_file():
            return f"{p.name} is missing"
        got = file_digest(p)
        if got["sha256"] != want["sha256"]:
            return (f"{p.name} changed ({got['rows']} rows, {got['bytes']} bytes; the marker "
                    f"says {want.get('rows')} rows, {want.get('bytes')} bytes)")
    return ""


# ---------------------------------------------------------------------------------------
# ownership
# ---------------------------------------------------------------------------------------
def read_record(out_dir: Path) -> dict | None:
    """The folder's sweep record, or None when there is none or it is unreadable."""
    p = Path(out_dir) / RECORD
    try:
        rec = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and rec.get("format") == RECORD_FORMAT else None


def write_record(out_dir: Path, identity: str, state: str, files: list[str] | None = None,
                 extra: dict | None = None) -> None:
    """Record that ``out_dir`` belongs to the sweep of config ``identity``."""
    rec = {"format": RECORD_FORMAT, "config": identity, "state": state,
           "files": sorted(files or [])}
    rec.update(extra or {})
    write_json_atomic(rec, Path(out_dir) / RECORD)


def folder_files(out_dir: Path) -> list[str]:
    """Every file under ``out_dir``, relative, sorted (folders themselves are not listed)."""
    out_dir = Path(out_dir)
    return sorted(str(p.relative_to(out_dir)) for p in out_dir.rglob("*")
                  if p.is_file() or p.is_symlink())


def _is_sweep_file(rel: str, record: dict | None) -> bool:
    parts = Path(rel).parts
    if record is not None and rel in set(record.get("files", ())):
        return True
    if len(parts) == 1:
        return rel in SWEEP_FILES or (record is not None and any(
            fnmatch.fnmatch(rel, pat) for pat in SWEEP_PATTERNS))
    if len(parts) == 2 and parts[0] == TASKS_DIR:
        return any(fnmatch.fnmatch(parts[1], pat) for pat in TASK_PATTERNS)
    if len(parts) == 2 and parts[0] == COMMON_DIR and record is not None:
        return any(fnmatch.fnmatch(parts[1], pat) for pat in COMMON_PATTERNS)
    return False


def _listing(out_dir: Path, rels: list[str]) -> str:
    shown = ", ".join(rels[:MAX_LISTED])
    more = len(rels) - MAX_LISTED
    return shown + (f" and {more} more" if more > 0 else "")


def plan_folder(out_dir: str | Path, identity: str, resume: bool = False,
                overwrite: bool = False) -> FolderPlan:
    """Decide how a sweep of config ``identity`` may use ``out_dir``; raise if it may not.

    Inspects only: nothing is created or removed here.
    """
    out_dir = Path(out_dir).expanduser()
    if resume and overwrite:
        raise OutputFolderError("--resume and --overwrite exclude each other: resume keeps "
                                "finished tasks, overwrite removes them")
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputFolderError(f"--output {out_dir} is a file; give a folder for the results")
    for anc in out_dir.parents:
        if anc.exists():
            if not anc.is_dir():
                raise OutputFolderError(f"--output {out_dir}: {anc} is a file, not a folder")
            break
    if not out_dir.exists():
        if resume:
            raise OutputFolderError(f"--resume: {out_dir} does not exist; there is nothing to "
                                    "resume (run without --resume)")
        return FolderPlan(out_dir, "new")
    files = folder_files(out_dir)
    if not files:
        if resume:
            raise OutputFolderError(f"--resume: {out_dir} is empty; there is nothing to resume "
                                    "(run without --resume)")
        return FolderPlan(out_dir, "new")
    record = read_record(out_dir)
    # Without a record only the known names count as a sweep's (an older harness version).
    foreign = [f for f in files if not _is_sweep_file(f, record)]
    if foreign:
        raise OutputFolderError(
            f"results folder {out_dir} holds {len(foreign)} file(s) no sweep wrote "
            f"({_listing(out_dir, foreign)}); the harness never removes them: move them or "
            "choose another --output")
    same = record is not None and record.get("config") == identity
    if resume:
        if not same:
            what = ("no sweep record" if record is None
                    else f"the results of another config ({record.get('config')})")
            raise OutputFolderError(
                f"--resume: {out_dir} holds {what}, not of this config ({identity}); resume "
                "with the config.toml stored there, use --overwrite to replace them, or "
                "choose another --output")
        # Temporary files of a run killed mid-write are ours and incomplete: removed.
        stale = tuple(out_dir / f for f in files if fnmatch.fnmatch(Path(f).name, ".*.tmp"))
        return FolderPlan(out_dir, "resume", stale)
    if not overwrite:
        whose = "this config's" if same else "another sweep's"
        raise OutputFolderError(
            f"results folder {out_dir} already holds {whose} results ({len(files)} files); "
            "use --resume to finish or verify them, --overwrite to replace them, or choose "
            "another --output")
    remove = tuple(out_dir / f for f in files)
    return FolderPlan(out_dir, "overwrite", remove)


def remove_planned(plan: FolderPlan) -> None:
    """Remove the previous sweep's files (``--overwrite``), after validation and start-up."""
    for p in plan.remove:
        try:
            p.unlink()
        except FileNotFoundError:
            pass
    tdir = plan.out_dir / TASKS_DIR
    if plan.remove and tdir.is_dir() and not any(tdir.iterdir()):
        shutil.rmtree(tdir, ignore_errors=True)
